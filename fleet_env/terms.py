"""Observation and reward terms, each declared once.

An observation term is a name, a meaning, its bounds and its value on a :class:`View` (named arrays of one
step for k copies x N followers); the observation's layout, its space and the env docstring's table all come
from :data:`OBSERVATION`. A reward term is a name and an unweighted value; :func:`reward_weights` keys the
weights of :class:`fleet_env.config.RewardConfig` by the same names, and :func:`rewards` returns the weighted
terms by name. Adding a term is one entry here (plus its test).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np

from fleet_env.vehicle import VehicleParams


@dataclass
class View:
    """One step of k copies, N followers (arrays with a leading copy axis), everything the terms read.

    Complex numbers are planar points and vectors (x + iy); ``frame`` turns world vectors into a follower's
    (believed) frame (exp(-i theta)). ``seen_*`` is what the follower knows of its target (the last
    broadcast it received, from where it believes it is; the truth on the ideal link), ``true_*`` is the
    truth (rewards, infos).
    """

    seen_error: np.ndarray  # (k, N) complex: the target's position in the follower's believed frame
    seen_heading_error: np.ndarray  # (k, N) theta_T - theta as the follower sees it
    seen_speed: np.ndarray  # (k, N) v_T
    seen_yaw_rate: np.ndarray  # (k, N) omega_T
    path: np.ndarray  # (k, N, P) complex: the previewed target positions in the follower's believed frame
    speed: np.ndarray  # (k, N) own v applied last step
    steering: np.ndarray  # (k, N) own gamma applied last step
    sensors: dict  # name -> (k, N, size) readings
    neighbours: np.ndarray  # (k, N, 4 k_nearest) (dx, dy, dvx, dvy) of the nearest other vehicles
    reconfiguring: np.ndarray  # (k,) 1.0 while the SFR runs
    broadcast_age: np.ndarray  # (k, N) how long ago the broadcast the follower holds was sent [s]
    true_distance: np.ndarray  # (k, N) |target - follower|
    true_cos_heading_error: np.ndarray  # (k, N) cos(theta_T - theta)
    jerk: np.ndarray  # (k, N) ((dv / dv_w)^2 + (dgamma / dgamma_w)^2) / 2 in [0, 1]: the command's change in one step against the actuator window (:func:`fleet_env.actions.window`)
    collided: np.ndarray  # (k, N) bool: a contact of this follower this step


@dataclass(frozen=True)
class ObsTerm:
    """One observation term: ``size(oc)`` values with bounds ``bounds(params, oc)`` -> (low, high) lists,
    computed by ``value(view)`` -> (k, N, size)."""

    name: str
    meaning: str
    bounds_doc: str
    size: Callable
    bounds: Callable
    value: Callable


def _col(a: np.ndarray) -> np.ndarray:
    return a[..., None]


def _v2(p: VehicleParams) -> float:
    return 2.0 * p.v_max


def _path_reach(p: VehicleParams, oc) -> float:
    return oc.max_error + _v2(p) * (oc.preview_times[-1] if oc.preview_times else 0.0)  # the farthest preview point


def _interleave(z: np.ndarray) -> np.ndarray:
    """(k, N, P) complex -> (k, N, 2P) as x0, y0, x1, y1, ..."""
    return z.view(float).reshape(z.shape[:-1] + (2 * z.shape[-1],)) if z.flags.c_contiguous else _interleave(np.ascontiguousarray(z))


def _sym(bound: Callable) -> Callable:
    return lambda p, oc: ([-bound(p, oc)], [bound(p, oc)])


OBSERVATION: tuple[ObsTerm, ...] = (
    ObsTerm("e_x", "target position ahead [m]", "+/- max_error", lambda oc: 1, _sym(lambda p, oc: oc.max_error),
            lambda w: _col(w.seen_error.real)),
    ObsTerm("e_y", "target position left [m]", "+/- max_error", lambda oc: 1, _sym(lambda p, oc: oc.max_error),
            lambda w: _col(w.seen_error.imag)),
    ObsTerm("sin_e_theta", "sin(theta_T - theta)", "+/- 1", lambda oc: 1, _sym(lambda p, oc: 1.0),
            lambda w: _col(np.sin(w.seen_heading_error))),
    ObsTerm("cos_e_theta", "cos(theta_T - theta)", "+/- 1", lambda oc: 1, _sym(lambda p, oc: 1.0),
            lambda w: _col(np.cos(w.seen_heading_error))),
    ObsTerm("target_speed", "v_T [m/s] (eq. (3))", "+/- 2 v_max", lambda oc: 1, _sym(lambda p, oc: _v2(p)),
            lambda w: _col(w.seen_speed)),
    ObsTerm("target_yaw_rate", "omega_T [rad/s] (eq. (4))", "+/- 2 v_max / r_c_min", lambda oc: 1,
            _sym(lambda p, oc: _v2(p) / p.r_c_min), lambda w: _col(w.seen_yaw_rate)),
    ObsTerm("target_path", "the target's position (x, y) [m] at each of the P ``preview_times`` ahead (default 1.5, 3, "
            "4.5, 6 s; ``Leader.preview``)", "+/- (max_error + 2 v_max t_P)", lambda oc: 2 * len(oc.preview_times),
            lambda p, oc: ([-_path_reach(p, oc)] * 2 * len(oc.preview_times), [_path_reach(p, oc)] * 2 * len(oc.preview_times)),
            lambda w: _interleave(w.path)),
    ObsTerm("speed", "own v applied last step [m/s]", "[0, v_max]", lambda oc: 1, lambda p, oc: ([0.0], [p.v_max]),
            lambda w: _col(w.speed)),
    ObsTerm("steering", "own gamma applied last step [rad]", "+/- gamma_max", lambda oc: 1, _sym(lambda p, oc: p.gamma_max),
            lambda w: _col(w.steering)),
    ObsTerm("lidar", "ranges of B beams from -pi (behind) counter-clockwise [m]", "[0, max_range]",
            lambda oc: oc.lidar.n_beams, lambda p, oc: ([0.0] * oc.lidar.n_beams, [oc.lidar.max_range] * oc.lidar.n_beams),
            lambda w: w.sensors["lidar"]),
    ObsTerm("neighbours", "k nearest other vehicles (leader included), nearest first: (dx, dy, dvx, dvy)",
            "+/- max_vehicle_distance, +/- 2 v_max", lambda oc: 4 * oc.k_nearest,
            lambda p, oc: ([-oc.max_vehicle_distance, -oc.max_vehicle_distance, -_v2(p), -_v2(p)] * oc.k_nearest,
                           [oc.max_vehicle_distance, oc.max_vehicle_distance, _v2(p), _v2(p)] * oc.k_nearest),
            lambda w: w.neighbours),
    ObsTerm("reconfiguring", "1 while the SFR changes the formation, else 0", "[0, 1]", lambda oc: 1,
            lambda p, oc: ([0.0], [1.0]), lambda w: w.reconfiguring[:, None, None]),  # (one for all followers)
    ObsTerm("broadcast_age", "how long ago the leader sent the broadcast the target terms (e_x .. target_path) come from "
            "[s]: 0 on the ideal link, the latency, more after lost packets", "[0, max_broadcast_age]", lambda oc: 1,
            lambda p, oc: ([0.0], [oc.max_broadcast_age]), lambda w: _col(w.broadcast_age)),
)


def layout(oc) -> dict[str, slice]:
    """Each term's slice of the observation vector."""
    out, j = {}, 0
    for term in OBSERVATION:
        n = term.size(oc)
        out[term.name] = slice(j, j + n)
        j += n
    return out


def bounds(params: VehicleParams, oc) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 of the observation vector."""
    low, high = [], []
    for term in OBSERVATION:
        lo, hi = term.bounds(params, oc)
        low += lo
        high += hi
    return np.asarray(low, dtype=np.float32), np.asarray(high, dtype=np.float32)


def observe(view: View, out: np.ndarray) -> np.ndarray:
    """The observations, before clipping to the bounds, written into ``out`` (k, N, D) (each term's values
    cast to ``out``'s dtype as they are written; a term's value may broadcast over the followers)."""
    j = 0
    for term in OBSERVATION:
        value = term.value(view)
        n = value.shape[-1]
        out[..., j : j + n] = value
        j += n
    if j != out.shape[-1]:
        raise ValueError(f"the observation terms give {j} values, out has {out.shape[-1]}")
    return out


def observation_table(oc) -> str:
    """The docstring's table of observation indices (markdown)."""
    lines = ["| index | name | meaning | bounds |", "|---|---|---|---|"]
    for term in OBSERVATION:
        sl = layout(oc)[term.name]
        idx = str(sl.start) if sl.stop - sl.start == 1 else f"{sl.start} .. {sl.stop - 1}"
        lines.append(f"| {idx} | {term.name} | {term.meaning} | {term.bounds_doc} |")
    return "\n".join(lines)


# ---------------------------------------------------------------------- rewards
#: Reward terms (unweighted; the weight of each is ``reward_weights(rc)[name]``), each a function of the view
#: and the config. Every step without a contact earns >= 0. Tracking is two terms (the derivation is in
#: :class:`fleet_env.config.RewardConfig`): the proximity p = 1 - min(d, tracking_clip) / tracking_clip,
#: sloped out to tracking_clip, and the precision exp(-d / precision_scale), steep near d = 0; heading and
#: smoothness are shaped inside p, so a follower far from its target earns nothing from them.
REWARD: dict[str, tuple[str, Callable]] = {
    "tracking": ("p", lambda w, rc: proximity(w, rc)),
    "precision": ("exp(-d / precision_scale)", lambda w, rc: np.exp(w.true_distance * (-1.0 / rc.precision_scale))),
    "heading": ("p (1 + cos e_theta) / 2", lambda w, rc: proximity(w, rc) * 0.5 * (1.0 + w.true_cos_heading_error)),
    "smoothness": ("p (1 - ((dv / dv_w)^2 + (dgamma / dgamma_w)^2) / 2)", lambda w, rc: proximity(w, rc) * (1.0 - w.jerk)),
    "collision": ("-1 on a step with any contact of this follower", lambda w, rc: -w.collided.astype(float)),
}


def proximity(view: View, rc) -> np.ndarray:
    """p = 1 - min(d, tracking_clip) / tracking_clip (k, N): 1 on the target, 0 from tracking_clip on."""
    return 1.0 - np.minimum(view.true_distance, rc.tracking_clip) * (1.0 / rc.tracking_clip)


@functools.lru_cache(maxsize=16)  # (a frozen config: read every step)
def reward_weights(rc) -> Mapping[str, float]:
    """The weights of :data:`REWARD`'s terms, by the same names (read-only)."""
    return MappingProxyType({"tracking": rc.w_tracking, "precision": rc.w_precision, "heading": rc.w_heading,
                             "smoothness": rc.w_smoothness, "collision": rc.collision_penalty})


def rewards(view: View, rc) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The reward (k, N) and its weighted terms by name."""
    weights = reward_weights(rc)
    terms = {name: weights[name] * fn(view, rc) for name, (_, fn) in REWARD.items()}
    total = sum(terms.values())
    return total, terms
