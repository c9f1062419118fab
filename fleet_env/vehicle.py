"""Car-like (tricycle) vehicle model, SPEC 1 / paper eq. (1).

State of vehicle ``i`` (reference point = rear-axle centre, world frame):
``pose[i] = (x [m], y [m], theta [rad])``, with speed ``v [m/s]`` and steering angle ``gamma [rad]``.

Kinematics, eq. (1)::

    x' = v cos(theta),   y' = v sin(theta),   theta' = v tan(gamma) / l_b

For a step of length ``dt`` with constant ``(v, gamma)`` the reference point moves along a circular arc of
curvature ``kappa = tan(gamma) / l_b`` and length ``ds = v dt``; :func:`arc_pose` integrates it exactly.
It is the one kinematics function of the project: the world, the leader's trajectory buffer, the
controllers and any vectorised path all call it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from fleet_env._validate import check_declared, declared, documented, section
from fleet_env._validate import positive as _positive
from fleet_env._jit import flat_args, kernel

#: Sample time of the paper's experiment, Sec. VI-A.
T_S = 0.1  # [s]


@documented
@dataclass(frozen=True)
class ActuatorLimits:
    """Actuator limits beyond the paper's kinematic model (SPEC 1), applied by the world to every vehicle
    whatever drives it. ``None`` = unlimited; ``ActuatorLimits(None, None)`` is the paper's pure model.

    Defaults, for the paper's electric VIPALAB cars (they are not in the paper): 3 m/s^2 (about 0.3 g, so
    0.3 m/s per 0.1 s step) and 1 rad/s of steering (57 deg/s at the wheels, 0.1 rad per step: lock to
    lock, 60 deg, in about a second).

    Attributes:
        max_accel: bound on |dv/dt| [m/s^2] (speeding up and braking).
        max_steer_rate: bound on |dgamma/dt| [rad/s].
    """

    max_accel: float | None = declared(3.0, float, 1e-3, 1e3, optional=True, unit="m/s^2")
    max_steer_rate: float | None = declared(1.0, float, 1e-3, 100.0, optional=True, unit="rad/s")

    def __post_init__(self) -> None:
        check_declared(self, "actuator")

    @cached_property  # frozen, so computed once (read every step)
    def active(self) -> bool:
        return self.max_accel is not None or self.max_steer_rate is not None


@documented
@dataclass(frozen=True)
class VehicleParams:
    """Vehicle parameters; defaults are the VIPALAB numbers of SPEC 1 (Table I, Sec. VI-A).

    Attributes:
        wheelbase: l_b [m], distance rear axle -> front wheel.
        v_max: top speed [m/s]; the model is forward only, v in [0, v_max].
        r_c_min: minimum turning radius of the reference point [m]; gamma_max = atan(l_b / r_c_min).
        length, width: footprint box [m] (Table I).
        rear_overhang: distance from the rear axle back to the rear bumper [m]; the default centres the
            footprint on the wheelbase.
        actuator: acceleration / steering-rate limits (:class:`ActuatorLimits`; on by default).
    """

    wheelbase: float = declared(1.63, float, 0.01, 100.0, unit="m")
    v_max: float = declared(2.5, float, 0.01, 100.0, unit="m/s")
    r_c_min: float = declared(2.83, float, 0.01, 1e3, unit="m")
    length: float = declared(1.96, float, 0.01, 100.0, unit="m")
    width: float = declared(1.30, float, 0.01, 100.0, unit="m")
    rear_overhang: float = declared(0.165, float, 0.0, 100.0, unit="m", note="at most length")  # = (length - wheelbase) / 2
    actuator: ActuatorLimits = section(ActuatorLimits)

    def __post_init__(self) -> None:
        check_declared(self, "vehicle")
        if self.rear_overhang > self.length:
            raise ValueError(f"vehicle.rear_overhang must lie in [0, length={self.length}], got {self.rear_overhang!r}")

    @cached_property  # frozen, so computed once (read every step)
    def gamma_max(self) -> float:
        """Steering bound [rad]: atan(l_b / r_c_min) (~30 deg for VIPALAB)."""
        return math.atan(self.wheelbase / self.r_c_min)

    @cached_property  # frozen, so computed once (read every step)
    def kappa_max(self) -> float:
        """Largest path curvature [1/m] = tan(gamma_max) / l_b = 1 / r_c_min."""
        return 1.0 / self.r_c_min

    @cached_property  # frozen, so computed once (read every step)
    def center_offset(self) -> float:
        """Distance [m] from the rear axle forward to the footprint's centre."""
        return self.length / 2.0 - self.rear_overhang

    @cached_property  # frozen, so computed once (read every step)
    def enclosing_radius(self) -> float:
        """R_v [m]: half-diagonal of the footprint around its centre (Fig. 3)."""
        return 0.5 * math.hypot(self.length, self.width)

    def footprint_local(self) -> np.ndarray:
        """Footprint corners (4, 2) in the vehicle frame (origin at the rear axle, x forward), CCW."""
        rear = -self.rear_overhang
        front = self.length - self.rear_overhang
        half_w = self.width / 2.0
        return np.array([[rear, -half_w], [front, -half_w], [front, half_w], [rear, half_w]])


def wrap_angle(angle):
    """Wrap angles to [-pi, pi) (floats stay floats)."""
    if not isinstance(angle, (float, np.ndarray)):  # (arrays as they are: the arithmetic makes them float)
        angle = np.asarray(angle, dtype=float)
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def arc_pose(x, y, theta, kappa, ds):
    """Exact integration of eq. (1) along an arc of curvature ``kappa`` [1/m] and length ``ds`` [m].

    With constant (v, gamma) over a step, ``kappa = tan(gamma) / l_b`` and ``ds = v dt``. The chord has
    length ``ds * sinc(kappa ds / 2)`` and direction ``theta + kappa ds / 2``; this form is exact for every
    ``kappa`` (straight line at ``kappa = 0``, circle of radius ``1 / kappa`` otherwise) with no division
    by the curvature. ``ds`` may be negative (travel backwards along the same arc). All arguments
    broadcast; returns ``(x, y, theta)`` with theta wrapped to [-pi, pi) (scalars for scalar arguments).
    The kernel :func:`arc` computes each element.
    """
    shape, args = flat_args((x, y, theta, kappa, ds))
    out = np.empty((3,) + shape)
    _arc_all(*args, out.reshape(3, -1))
    return (out[0], out[1], out[2]) if out.ndim > 1 else (out[0][()], out[1][()], out[2][()])


@kernel
def arc(x, y, theta, kappa, ds):
    """:func:`arc_pose` of one pose (eq. (1) along an exact arc): (x', y', theta')."""
    half = kappa * ds * 0.5
    safe = 1e-300 if half == 0.0 else half  # sin(h) / h with h = 1e-300 at 0: exactly 1
    chord = ds * (math.sin(safe) / safe)
    heading = theta + half
    return x + chord * math.cos(heading), y + chord * math.sin(heading), (heading + half + math.pi) % (2.0 * math.pi) - math.pi


@kernel
def _arc_all(x, y, theta, kappa, ds, out):
    """:func:`arc` of every element of the flat arrays into ``out`` (3, n)."""
    for i in range(len(x)):
        out[0, i], out[1, i], out[2, i] = arc(x[i], y[i], theta[i], kappa[i], ds[i])


def curvature(gamma, wheelbase: float):
    """Path curvature [1/m] of the reference point for steering angle gamma, eq. (1): tan(gamma) / l_b."""
    return np.tan(gamma) / wheelbase


def clip_commands(v, gamma, params: VehicleParams):
    """Clip commands to the model's range: v in [0, v_max], |gamma| <= gamma_max (SPEC 1)."""
    g_max = params.gamma_max
    return np.minimum(np.maximum(v, 0.0), params.v_max), np.minimum(np.maximum(gamma, -g_max), g_max)


def apply_actuator_limits(v_cmd, gamma_cmd, v_prev, gamma_prev, params: VehicleParams, dt: float):
    """Commands after the optional acceleration and steering-rate limits (identity when they are off)."""
    limits = params.actuator
    v_cmd, gamma_cmd = np.asarray(v_cmd, dtype=float), np.asarray(gamma_cmd, dtype=float)
    if limits.max_accel is not None:
        dv = limits.max_accel * dt
        v_cmd = np.minimum(np.maximum(v_cmd, np.subtract(v_prev, dv)), np.add(v_prev, dv))
    if limits.max_steer_rate is not None:
        dg = limits.max_steer_rate * dt
        gamma_cmd = np.minimum(np.maximum(gamma_cmd, np.subtract(gamma_prev, dg)), np.add(gamma_prev, dg))
    return v_cmd, gamma_cmd


def step(pose, v_prev, gamma_prev, v_cmd, gamma_cmd, params: VehicleParams, dt: float = T_S):
    """Advance all vehicles one step of ``dt`` [s] (vectorised over the leading axis).

    Args:
        pose: (N, 3) array of (x, y, theta).
        v_prev, gamma_prev: (N,) speed and steering applied over the previous step (used only by the
            actuator limits).
        v_cmd, gamma_cmd: (N,) requested commands.

    Returns:
        ``(new_pose, v, gamma)``: the new (N, 3) poses and the (v, gamma) actually applied, after clipping
        to [0, v_max] x [-gamma_max, gamma_max] and the optional actuator limits. (v, gamma) are held
        constant over the step and integrated exactly with :func:`arc_pose`.
    """
    pose = np.asarray(pose, dtype=float)
    if pose.ndim != 2 or pose.shape[1] != 3:
        raise ValueError(f"pose must have shape (N, 3), got {pose.shape}")
    if not dt > 0.0:
        _positive("dt", dt)
    n = len(pose)
    v, gamma = applied_commands(v_cmd, gamma_cmd, v_prev, gamma_prev, params, dt)
    if np.shape(v) != (n,):
        v = np.broadcast_to(v, (n,)).astype(float)
    if np.shape(gamma) != (n,):
        gamma = np.broadcast_to(gamma, (n,)).astype(float)
    return advance(pose, v, gamma, params, dt), v, gamma


def applied_commands(v_cmd, gamma_cmd, v_prev, gamma_prev, params: VehicleParams, dt: float):
    """The (v, gamma) a vehicle applies for requested commands (:func:`step`'s): clipped to the model's
    range, then, when they are on, the actuator limits relative to (``v_prev``, ``gamma_prev``) and the
    range again. All arguments broadcast; ``dt`` > 0 is the caller's to check (:func:`step` does)."""
    v, gamma = clip_commands(v_cmd, gamma_cmd, params)
    if params.actuator.active:
        v, gamma = apply_actuator_limits(v, gamma, v_prev, gamma_prev, params, dt)
        v, gamma = clip_commands(v, gamma, params)
    return v, gamma


def advance(pose: np.ndarray, v: np.ndarray, gamma: np.ndarray, params: VehicleParams, dt: float) -> np.ndarray:
    """Poses (..., 3) one step of ``dt`` later with (v, gamma) (...,) applied, exactly along the arc
    (:func:`arc_pose`; :func:`step` with the commands already applied)."""
    pose = np.asarray(pose, dtype=float)
    out = np.empty_like(pose)
    out[..., 0], out[..., 1], out[..., 2] = arc_pose(pose[..., 0], pose[..., 1], pose[..., 2], curvature(gamma, params.wheelbase), v * dt)
    return out


def footprints(pose, params: VehicleParams) -> np.ndarray:
    """World-frame footprint corners (N, 4, 2) for (N, 3) poses (counter-clockwise)."""
    pose = np.asarray(pose, dtype=float)
    local = params.footprint_local()
    c, s = np.cos(pose[:, 2:3]), np.sin(pose[:, 2:3])
    out = np.empty((len(pose), 4, 2))
    out[:, :, 0] = pose[:, 0:1] + c * local[:, 0] - s * local[:, 1]
    out[:, :, 1] = pose[:, 1:2] + s * local[:, 0] + c * local[:, 1]
    return out


def footprint_centres(pose, params: VehicleParams) -> np.ndarray:
    """World-frame centres (N, 2) of the footprints (the lidar origin and the R_v circle centre)."""
    pose = np.asarray(pose, dtype=float)
    off = params.center_offset
    return pose[:, :2] + off * np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], axis=1)
