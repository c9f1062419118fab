"""The one mapping between the env's normalised actions and vehicle commands (every policy uses it).

``Box(-1, 1, (2,))`` per follower; finite values outside [-1, 1] are clipped. Two parameterisations
(``ActionConfig.mode``), both through :class:`ActionMap`:

* ``"rate"`` (the default since env v4): the action is the change of the command, scaled to what the
  actuator allows in one step: v = v_prev + a0 * dv_w, gamma = gamma_prev + a1 * dgamma_w (then clipped to
  [0, v_max] x [-gamma_max, gamma_max]), with (v_prev, gamma_prev) the command the vehicle applied last step
  (the observation's ``speed`` and ``steering``) and the window (dv_w, dgamma_w) = (max_accel, max_steer_rate)
  * T_s (0.3 m/s, 0.1 rad by default; v_max and 2 gamma_max when a limit is off). Every action in the box is
  reachable, a = 0 holds the command.
* ``"absolute"`` (env v0-v3): a0 -> v = (a0 + 1) / 2 * v_max in [0, v_max] (forward only), a1 -> gamma =
  a1 * gamma_max; the actuator limits then keep the change within the window, so only the actions within
  about +/-0.24 x +/-0.19 of the box around the current command have an effect of their own.

Either way the world applies the actuator limits after the mapping (a no-op for a rate action).
:meth:`ActionMap.actions` is the inverse (clipped to the box), for controllers that compute (v, gamma); a
speed below 0 there is the rate toward it, which the floor at 0 turns into a stop.
``docs/design_choices.md`` has the measured comparison behind the default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fleet_env._validate import check_declared, declared, documented
from fleet_env.vehicle import VehicleParams

MODES = ("rate", "absolute")


@documented
@dataclass(frozen=True)
class ActionConfig:
    """How a follower's normalised action maps to its command (:mod:`fleet_env.actions`): ``mode`` "rate"
    (the change of the command within one step's actuator window) or "absolute" (the command itself)."""

    mode: str = declared("rate", str, choices=MODES)

    def __post_init__(self) -> None:
        check_declared(self, "action")


def window(params: VehicleParams, dt: float) -> tuple[float, float]:
    """(dv_w, dgamma_w): the most the command can change in one step of ``dt`` [s] under the actuator
    limits (v_max and 2 gamma_max, the whole range, where a limit is off)."""
    limits = params.actuator
    dv = limits.max_accel * dt if limits.max_accel is not None else params.v_max
    dg = limits.max_steer_rate * dt if limits.max_steer_rate is not None else 2.0 * params.gamma_max
    return dv, dg


class ActionMap:
    """The mapping of :mod:`fleet_env.actions` for one vehicle model, time step and ``mode``."""

    def __init__(self, params: VehicleParams, dt: float, mode: str = "rate"):
        if mode not in MODES:
            raise ValueError(f"action.mode must be one of {list(MODES)}, got {mode!r}")
        self.params, self.dt, self.mode = params, float(dt), mode
        self.dv, self.dgamma = window(params, dt)

    def commands(self, actions: np.ndarray, v_prev, gamma_prev) -> tuple[np.ndarray, np.ndarray]:
        """(v, gamma), each of shape ``actions.shape[:-1]``, for actions (..., 2) (clipped to [-1, 1] first)
        of vehicles that applied (``v_prev``, ``gamma_prev``) last step (read in "rate" mode only)."""
        a = np.minimum(np.maximum(np.asarray(actions, dtype=float), -1.0), 1.0)
        p = self.params
        if self.mode == "absolute":
            return (a[..., 0] + 1.0) * (0.5 * p.v_max), a[..., 1] * p.gamma_max
        g = p.gamma_max
        v = np.minimum(np.maximum(np.add(v_prev, a[..., 0] * self.dv), 0.0), p.v_max)
        return v, np.minimum(np.maximum(np.add(gamma_prev, a[..., 1] * self.dgamma), -g), g)

    def actions(self, v, gamma, v_prev, gamma_prev) -> np.ndarray:
        """The actions (..., 2) float32 that command (v, gamma) from (``v_prev``, ``gamma_prev``), the
        inverse of :meth:`commands`, clipped to the box: in "rate" mode a command beyond the window gives
        the window's edge, which is what the actuator limits would have applied. A speed below 0 (a
        controller that wants to stop harder than a forward-only car can) is not raised to 0 first: its
        action is the rate toward it, which the floor at 0 turns into the same stop, so an expert's label
        at rest says how hard it brakes (a learner regressing on labels of exactly 0 there creeps
        forward on a small bias)."""
        v, gamma = np.asarray(v, dtype=float), np.asarray(gamma, dtype=float)
        p = self.params
        if self.mode == "absolute":
            a0, a1 = 2.0 * v / p.v_max - 1.0, gamma / p.gamma_max
        else:
            v = np.minimum(v, p.v_max)  # (not raised to 0: see the docstring)
            gamma = np.minimum(np.maximum(gamma, -p.gamma_max), p.gamma_max)
            a0, a1 = (v - np.asarray(v_prev, dtype=float)) / self.dv, (gamma - np.asarray(gamma_prev, dtype=float)) / self.dgamma
        out = np.stack(np.broadcast_arrays(a0, a1), axis=-1).astype(np.float32)
        return np.clip(out, -1.0, 1.0, out=out)


def check_action(action, who: str) -> np.ndarray:
    """One agent's action as float64 (2,), or ValueError naming ``who``: strings, dicts, objects, bool and
    complex values, a wrong shape and non-finite values are rejected."""
    if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind == "f":  # (the common case, fast)
        arr = action.astype(float)
        if math.isfinite(arr[0]) and math.isfinite(arr[1]):
            return arr
    arr = np.asarray(action) if not isinstance(action, (str, bytes, dict)) else None
    if arr is None or arr.dtype.kind not in "fiu":
        kind = type(action).__name__ if arr is None else str(arr.dtype)
        raise ValueError(f"action for {who} must be 2 real numbers, got {kind}: {action!r}")
    if arr.shape != (2,):
        raise ValueError(f"action for {who} must have shape (2,), got {arr.shape}")
    arr = arr.astype(float)
    if not np.isfinite(arr).all():
        raise ValueError(f"action for {who} is not finite: {arr.tolist()}")
    return arr


def check_batch(actions, shape: tuple[int, int, int], who) -> np.ndarray:
    """A batch of actions (copies, N, 2) as float64, or ValueError naming the first bad (copy, agent):
    ``who(copy, i)`` names it."""
    arr = np.asarray(actions) if not isinstance(actions, (str, bytes, dict)) else None
    if arr is None or arr.dtype.kind not in "fiu":
        kind = type(actions).__name__ if arr is None else str(arr.dtype)
        raise ValueError(f"actions must be an array of real numbers of shape {shape}, got {kind}")
    if arr.shape != shape:
        raise ValueError(f"actions must have shape {shape} (copies, followers, 2), got {arr.shape}")
    arr = arr.astype(float)
    finite = np.isfinite(arr).all(axis=-1)
    if not finite.all():
        c, i = (int(j) for j in np.argwhere(~finite)[0])
        raise ValueError(f"action for {who(c, i)} is not finite: {arr[c, i].tolist()}")
    return arr
