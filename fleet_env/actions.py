"""The one mapping between the env's normalised actions and vehicle commands (every policy uses it).

``Box(-1, 1, (2,))`` per follower: a0 -> v = (a0 + 1) / 2 * v_max in [0, v_max] (forward only), a1 -> gamma =
a1 * gamma_max; finite values outside [-1, 1] are clipped. :func:`to_actions` is the inverse (clipped to the
box), for controllers that compute (v, gamma).
"""

from __future__ import annotations

import math

import numpy as np

from fleet_env.vehicle import VehicleParams


def to_commands(actions: np.ndarray, params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """(v, gamma), each of shape ``actions.shape[:-1]``, for actions (..., 2) (clipped to [-1, 1] first)."""
    a = np.minimum(np.maximum(np.asarray(actions, dtype=float), -1.0), 1.0)
    return (a[..., 0] + 1.0) * (0.5 * params.v_max), a[..., 1] * params.gamma_max


def to_actions(v, gamma, params: VehicleParams) -> np.ndarray:
    """The actions (..., 2) float32 that command (v, gamma) (the inverse of :func:`to_commands`, clipped)."""
    v, gamma = np.asarray(v, dtype=float), np.asarray(gamma, dtype=float)
    out = np.stack([2.0 * v / params.v_max - 1.0, gamma / params.gamma_max], axis=-1).astype(np.float32)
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
