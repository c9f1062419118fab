"""The global state for centralised critics: every vehicle, every target, the formation and its phase.

Declared once, as the observation is (:mod:`fleet_env.terms`): each term is a name, a meaning, its bounds
and its value on the engine's arrays; the layout, the ``state_space`` Box and the table below come from
:data:`STATE`. Positions and headings are in the leader's frame (x forward, y left, rear axles), so the
state does not grow with the route; relative positions are clipped to +/- ``reach`` = 2 max_vehicle_distance
(40 m by default). For N followers (D = 6 + 14 N values):

| term | size | meaning | bounds |
|---|---|---|---|
| leader | 4 | sin theta_L, cos theta_L (world frame), v_L [m/s], gamma_L [rad] | +/- 1, +/- 1, [0, v_max], +/- gamma_max |
| follower_position | 2N | each follower's (x, y) [m] | +/- reach |
| follower_heading | 2N | sin, cos of theta_i - theta_L | +/- 1 |
| follower_command | 2N | v_i [m/s], gamma_i [rad] applied last step | [0, v_max], +/- gamma_max |
| target_position | 2N | each virtual target's (x, y) [m] (eq. (2)) | +/- reach |
| target_heading | 2N | sin, cos of theta_Ti - theta_L | +/- 1 |
| target_velocity | 2N | v_Ti [m/s], omega_Ti [rad/s] (eq. (3)-(4)) | +/- 2 v_max, +/- 2 v_max / r_c_min |
| formation | 2N | (h_i, l_i) [m] now (eq. (2)) | +/- reach |
| phase | 2 | reconfiguring (0 or 1), route progress [0, 1] | [0, 1] |

Rows are follower 0, 1, ... within each term; a term's pairs are interleaved (x0, y0, x1, y1, ...).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class StateTerm:
    name: str
    size: Callable  # (n_followers) -> int
    bounds: Callable  # (params, reach, n) -> (low, high) lists
    value: Callable  # (engine, sel) -> (k, size)


def _frame(engine, sel):
    """Rear axles (k, V) complex in the leader's frame, and the headings relative to the leader's."""
    pose = engine.pose[sel]
    th_L = pose[:, 0:1, 2]
    rot = np.cos(th_L) - 1j * np.sin(th_L)
    return rot, pose[:, 0:1, 0] + 1j * pose[:, 0:1, 1], th_L


def _pairs(z: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(z).view(float).reshape(len(z), -1)


def _rel_positions(engine, sel, xy):
    rot, origin, _ = _frame(engine, sel)
    return _pairs((xy[..., 0] + 1j * xy[..., 1] - origin) * rot)


def _rel_headings(engine, sel, th):
    th_L = engine.pose[sel][:, 0:1, 2]
    return np.stack([np.sin(th - th_L), np.cos(th - th_L)], axis=-1).reshape(len(th), -1)


def _sym(n_values, bound):
    return lambda p, r, n: ([-bound(p, r)] * n_values(n), [bound(p, r)] * n_values(n))


STATE: tuple[StateTerm, ...] = (
    StateTerm("leader", lambda n: 4,
              lambda p, r, n: ([-1.0, -1.0, 0.0, -p.gamma_max], [1.0, 1.0, p.v_max, p.gamma_max]),
              lambda e, s: np.stack([np.sin(e.pose[s][:, 0, 2]), np.cos(e.pose[s][:, 0, 2]), e.v[s][:, 0], e.gamma[s][:, 0]], axis=-1)),
    StateTerm("follower_position", lambda n: 2 * n, _sym(lambda n: 2 * n, lambda p, r: r),
              lambda e, s: _rel_positions(e, s, e.pose[s][:, 1:, :2])),
    StateTerm("follower_heading", lambda n: 2 * n, _sym(lambda n: 2 * n, lambda p, r: 1.0),
              lambda e, s: _rel_headings(e, s, e.pose[s][:, 1:, 2])),
    StateTerm("follower_command", lambda n: 2 * n, lambda p, r, n: ([0.0, -p.gamma_max] * n, [p.v_max, p.gamma_max] * n),
              lambda e, s: np.stack([e.v[s][:, 1:], e.gamma[s][:, 1:]], axis=-1).reshape(len(e.v[s]), -1)),
    StateTerm("target_position", lambda n: 2 * n, _sym(lambda n: 2 * n, lambda p, r: r),
              lambda e, s: _rel_positions(e, s, e.target_pose[s][..., :2])),
    StateTerm("target_heading", lambda n: 2 * n, _sym(lambda n: 2 * n, lambda p, r: 1.0),
              lambda e, s: _rel_headings(e, s, e.target_pose[s][..., 2])),
    StateTerm("target_velocity", lambda n: 2 * n,
              lambda p, r, n: ([-2 * p.v_max, -2 * p.v_max / p.r_c_min] * n, [2 * p.v_max, 2 * p.v_max / p.r_c_min] * n),
              lambda e, s: np.stack([e.target_v[s], e.target_omega[s]], axis=-1).reshape(len(e.target_v[s]), -1)),
    StateTerm("formation", lambda n: 2 * n, _sym(lambda n: 2 * n, lambda p, r: r),
              lambda e, s: np.array([e.copies[c].leader.formation for c in np.arange(e.n_copies)[s].tolist()]).reshape(-1, 2 * e.n_followers)),
    StateTerm("phase", lambda n: 2, lambda p, r, n: ([0.0, 0.0], [1.0, 1.0]),
              lambda e, s: np.array([[float(L.reconfiguring), min(1.0, L.progress / max(L.route.length, 1e-9))]
                                     for L in (e.copies[c].leader for c in np.arange(e.n_copies)[s].tolist())])),
)


def state_layout(n: int) -> dict[str, slice]:
    out, j = {}, 0
    for term in STATE:
        out[term.name] = slice(j, j + term.size(n))
        j += term.size(n)
    return out


def state_bounds(params, reach: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    low, high = [], []
    for term in STATE:
        lo, hi = term.bounds(params, reach, n)
        low += lo
        high += hi
    return np.asarray(low, dtype=np.float32), np.asarray(high, dtype=np.float32)


def global_state(engine, idx=None) -> np.ndarray:
    """The state (k, D) float32 of the copies ``idx`` (None: all), clipped to its bounds."""
    sel = slice(None) if idx is None else idx
    out = np.concatenate([term.value(engine, sel) for term in STATE], axis=-1).astype(np.float32)
    return np.clip(out, engine.state_low, engine.state_high, out=out)
