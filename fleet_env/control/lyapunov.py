"""Lyapunov target-reaching control law (Sec. III-B, ref. [46]; SPEC 5), on arrays of vehicles.

Errors of a vehicle at (x, y, theta) to a target (x_T, y_T, theta_T) moving at (v_T, omega_T), in the
vehicle frame::

    e_x = cos(theta)(x_T - x) + sin(theta)(y_T - y),  e_y = -sin(theta)(x_T - x) + cos(theta)(y_T - y)
    e_theta = wrap(theta_T - theta),  d = sqrt(e_x^2 + e_y^2),  e_RT = wrap(theta_T - atan2(y_T - y, x_T - x))
    c_T = omega_T / v_T  (0 when v_T = 0)

Law::

    c_c = c_T / cos(e_theta) + K_theta tan(e_theta) + (K_d e_y - K_l d sin(e_RT) cos(e_theta)) / (K_o cos(e_theta))
          + K_RT sin^2(e_RT) * s / (s^2 + eps^2),   s = sin(e_theta) cos(e_theta)
    v_b = K_x (K_d e_x + K_l d sin(e_RT) sin(e_theta) + K_o sin(e_theta) c_c)
    v = v_T cos(e_theta) + v_b,   gamma = atan(l_b c_c)   (then clipped to the vehicle's range)

Lyapunov function V = 1/2 K_d d^2 + 1/2 K_l (d sin e_RT)^2 + K_o (1 - cos e_theta), with (unclipped)
V' = -v_b^2 / K_x - v_T K_o (K_theta sin^2 e_theta + K_RT sin^2 e_RT s^2 / (s^2 + eps^2))
     + K_l omega_T d^2 sin e_RT cos e_RT  <= 0 for static and straight-moving targets.

The K_RT term of the original law, K_RT sin^2 e_RT / (sin e_theta cos e_theta), is singular at e_theta = 0;
SPEC 5's regularisation s / (s^2 + eps^2) keeps V' <= 0. The law assumes |e_theta| < pi/2; e_theta is
saturated to +/- ``e_theta_max``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from fleet_env._jit import flat_args, kernel
from fleet_env._validate import check_declared, declared, documented
from fleet_env.vehicle import VehicleParams, clip_commands


@documented
@dataclass(frozen=True)
class LyapunovGains:
    """Gains of the target-reaching law. Defaults: the first set reported for the thesis (SPEC 5),
    (K_d, K_l, K_o, K_x, K_RT, K_theta) = (1, 2.2, 8, 0.1, 0.01, 0.6), which settles to centimetres behind a
    target moving at 1.2 m/s, except K_x raised from 0.1 to 0.5: the longitudinal error then decays with a
    2 s time constant instead of 10 s (measured in tests/test_control.py); ``eps`` regularises the K_RT
    term; ``e_theta_max`` [rad] saturates e_theta (below pi/2, where the law is singular). The gains'
    units follow from the law (K_x multiplies [m] into [m/s]: [1/s]); ``eps`` is unitless (a value of
    sin e_theta cos e_theta)."""

    K_d: float = declared(1.0, float, 1e-3, 100.0)
    K_l: float = declared(2.2, float, 1e-3, 100.0)
    K_o: float = declared(8.0, float, 1e-3, 100.0)
    K_x: float = declared(0.5, float, 1e-3, 100.0)
    K_RT: float = declared(0.01, float, 0.0, 100.0)
    K_theta: float = declared(0.6, float, 1e-3, 100.0)
    eps: float = declared(0.05, float, 1e-6, 10.0)
    e_theta_max: float = declared(1.4, float, 0.0, math.pi / 2, open_low=True, open_high=True, unit="rad")

    def __post_init__(self) -> None:
        check_declared(self, "gains")


class TrackingErrors(NamedTuple):
    """Errors of SPEC 5, each (N,): e_x, e_y [m] (vehicle frame), e_theta, e_RT
    [rad], d [m]. A named tuple: built at every control step, where a frozen dataclass costs ~3x more."""

    e_x: np.ndarray
    e_y: np.ndarray
    e_theta: np.ndarray
    e_RT: np.ndarray
    d: np.ndarray


def tracking_errors(pose, target_pose) -> TrackingErrors:
    """Errors of SPEC 5 for (..., 3) vehicle poses and (..., 3) target poses (:func:`pose_errors`)."""
    shape, (pose, target) = flat_args((pose, target_pose), (1, 1))
    out = np.empty((5,) + shape)
    _pose_errors_all(pose, target, out.reshape(5, -1))
    return TrackingErrors(*out)


def errors_from_frame(e_x, e_y, e_theta) -> TrackingErrors:
    """Errors from the target's position and heading in the vehicle frame (what a follower observes):
    :func:`frame_errors`."""
    shape, arrays = flat_args((e_x, e_y, e_theta))
    out = np.empty((5,) + shape)
    _frame_errors_all(*arrays, out.reshape(5, -1))
    return TrackingErrors(*out)


@kernel
def frame_errors(e_x, e_y, e_theta):
    """(e_x, e_y, e_theta, e_RT, d) of SPEC 5 from the target's position and heading in the vehicle frame:
    e_RT = wrap(theta_T - atan2(y_T - y, x_T - x)) = wrap(e_theta - atan2(e_y, e_x)), d = |(e_x, e_y)|,
    angles wrapped to [-pi, pi) as :func:`fleet_env.vehicle.wrap_angle`."""
    e_theta = (e_theta + math.pi) % (2.0 * math.pi) - math.pi
    e_RT = (e_theta - math.atan2(e_y, e_x) + math.pi) % (2.0 * math.pi) - math.pi
    return e_x, e_y, e_theta, e_RT, math.hypot(e_x, e_y)


@kernel
def _frame_errors_all(e_x, e_y, e_theta, out):
    """:func:`frame_errors` of each element, into ``out`` (5, n)."""
    for j in range(len(e_x)):
        out[0, j], out[1, j], out[2, j], out[3, j], out[4, j] = frame_errors(e_x[j], e_y[j], e_theta[j])


@kernel
def pose_errors(x, y, th, x_T, y_T, th_T):
    """(e_x, e_y, e_theta, e_RT, d) of SPEC 5 (the module docstring) for one vehicle at (x, y, th) and its
    target at (x_T, y_T, th_T): the target in the vehicle frame, then :func:`frame_errors`."""
    dx, dy = x_T - x, y_T - y
    c, s = math.cos(th), math.sin(th)
    return frame_errors(c * dx + s * dy, c * dy - s * dx, th_T - th)


@kernel
def _pose_errors_all(pose, target, out):
    """:func:`pose_errors` for each row of ``pose`` and ``target`` (n, 3), into ``out`` (5, n)."""
    for j in range(len(pose)):
        out[0, j], out[1, j], out[2, j], out[3, j], out[4, j] = pose_errors(pose[j, 0], pose[j, 1], pose[j, 2], target[j, 0], target[j, 1], target[j, 2])


def curvature_command(err: TrackingErrors, v_T, omega_T, gains: LyapunovGains):
    """c_c and v_b of the law (SPEC 5), each (N,), before clipping."""
    c_c, v_b, _ = _law_arrays(err, v_T, omega_T, gains)
    return c_c, v_b


def lyapunov_control(err: TrackingErrors, v_T, omega_T, gains: LyapunovGains, params: VehicleParams, below_zero: bool = False):
    """Commands ``(v, gamma)`` of the law, clipped to v in [0, v_max], |gamma| <= gamma_max; with
    ``below_zero`` a speed below 0 (the law asking a forward-only car to back up: it stops) is kept, for
    :meth:`fleet_env.actions.ActionMap.actions` to turn into a braking label."""
    c_c, v_b, v = _law_arrays(err, v_T, omega_T, gains)
    v_c, gamma = clip_commands(v, np.arctan(params.wheelbase * c_c), params)
    return (np.minimum(v, params.v_max) if below_zero else v_c), gamma


def _law_arrays(err: TrackingErrors, v_T, omega_T, gains: LyapunovGains):
    """(c_c, v_b, v = v_T cos(e_theta) + v_b) of the law (SPEC 5) for errors and target motion that
    broadcast together, in :func:`_law`."""
    shape, arrays = flat_args((err.e_x, err.e_y, err.e_theta, err.e_RT, err.d, v_T, omega_T))
    c_c, v_b, v = np.empty(shape), np.empty(shape), np.empty(shape)
    g = gains
    _law(*arrays, g.K_d, g.K_l, g.K_o, g.K_x, g.K_RT, g.K_theta, g.eps, g.e_theta_max,
         c_c.reshape(-1), v_b.reshape(-1), v.reshape(-1))
    return c_c, v_b, v


@kernel
def _law(e_x, e_y, e_theta, e_RT, d, v_T, omega_T, K_d, K_l, K_o, K_x, K_RT, K_theta, eps, e_theta_max, c_c, v_b, v):
    """:func:`law` for each vehicle j, into c_c, v_b and v (unclipped)."""
    for j in range(len(e_x)):
        c_c[j], v_b[j], v[j] = law(e_x[j], e_y[j], e_theta[j], e_RT[j], d[j], v_T[j], omega_T[j], K_d, K_l, K_o, K_x, K_RT, K_theta, eps, e_theta_max)


@kernel
def law(e_x, e_y, e_theta, e_RT, d, v_T, omega_T, K_d, K_l, K_o, K_x, K_RT, K_theta, eps, e_theta_max):
    """The law of SPEC 5 (the module docstring) for one vehicle: (c_c, v_b, v) unclipped, with c_T =
    omega_T / v_T (0 for a static target) and e_theta saturated to +/- e_theta_max."""
    e_th = min(max(e_theta, -e_theta_max), e_theta_max)
    se, ce = math.sin(e_th), math.cos(e_th)
    srt = math.sin(e_RT)
    c_T = omega_T / v_T if v_T != 0.0 else 0.0
    s = se * ce
    c = (c_T / ce + K_theta * se / ce + (K_d * e_y - K_l * d * srt * ce) / (K_o * ce)
         + K_RT * srt**2 * s / (s * s + eps**2))
    v_b = K_x * (K_d * e_x + K_l * d * srt * se + K_o * se * c)
    return c, v_b, v_T * ce + v_b


def lyapunov_value(err: TrackingErrors, gains: LyapunovGains):
    """V = 1/2 K_d d^2 + 1/2 K_l (d sin e_RT)^2 + K_o (1 - cos e_theta) (SPEC 5)."""
    g = gains
    return 0.5 * g.K_d * err.d**2 + 0.5 * g.K_l * (err.d * np.sin(err.e_RT)) ** 2 + g.K_o * (1.0 - np.cos(err.e_theta))


def lyapunov_derivative(err: TrackingErrors, v_T, omega_T, gains: LyapunovGains):
    """Closed-form V' for the unclipped law (SPEC 5, with the regularised K_RT term)."""
    g = gains
    c_c, v_b = curvature_command(err, v_T, omega_T, gains)
    se, ce = np.sin(err.e_theta), np.cos(err.e_theta)
    s = se * ce
    srt, crt = np.sin(err.e_RT), np.cos(err.e_RT)
    return (
        -(v_b**2) / g.K_x
        - np.asarray(v_T) * g.K_o * (g.K_theta * se**2 + g.K_RT * srt**2 * s * s / (s * s + g.eps**2))
        + g.K_l * np.asarray(omega_T) * err.d**2 * srt * crt
    )
