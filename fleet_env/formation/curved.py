"""Formations on curved leader paths: eq. (2) on every path the leader limits allow (SPEC 2-4).

:func:`fleet_env.formation.certify` is exact in formation coordinates, but on a curved leader path the
Cartesian distances differ: a target at (h_i, l_i) sits at the leader's recorded pose s_L + h_i shifted by
l_i along that pose's normal (eq. (2)), so two targets at different h on the inside of a turn come closer
than their (h, l) gap (SPEC 3: "the structure deforms"). The leader's curvature is bounded by eq. (30),
|kappa| <= 1 / (r_c_min + l_m), so the formation only ever meets paths of bounded curvature.

:func:`curved_clearance` evaluates eq. (2) on a family of such paths over the stretch the formation covers
(the leader at the origin, heading +x, the path behind it): every constant curvature in
+/- kappa_max or half of it over turns bounded by the route's corners, starting anywhere along the formation
(entering a turn, leaving one, two corners in a row, an S-bend), for each formation the trajectory may carry (the fixed
formations and samples of every reconfiguration's exact trajectory), pairs of targets and each target with
the leader. It returns the closest approach: a sampled certificate, checked against whole leader-only
episodes in tests/test_scenarios.py.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fleet_env.formation.sfr import propagate
from fleet_env.formation.shapes import as_formation
from fleet_env.vehicle import arc_pose

_KAPPA_FRACTIONS = (1.0, 0.5)  # arcs at kappa_max and half of it, either way
_STARTS = 8  # where the first arc starts, spread over the formation's depth behind the leader


class Clearance(NamedTuple):
    """Closest approach of two targets (or a target and the leader) on the bounded-curvature paths.

    Attributes:
        distance: the closest approach [m].
        pair: (i, j), i < j, or (i, -1) for target i and the leader.
        formation: the formation (N, 2) in which it happens.
        path: the leader path's pieces (3, 2) of (curvature [1/m], length [m]) laid back from the leader.
    """

    distance: float
    pair: tuple[int, int]
    formation: np.ndarray
    path: np.ndarray


def sfr_samples(A, F_from, F_to, n: int = 60, settle: float = 1e-3) -> np.ndarray:
    """The formation along the exact SFR trajectory f(t) = F^n - expm(A t) E0 (eq. (7)), (n, N, 2), at n
    times from 0 until |E| has fallen to ``settle`` |E0| (time scaling does not change this path)."""
    F_from, F_to = as_formation(F_from, "F_from"), as_formation(F_to, "F_to", n=len(F_from))
    A = np.asarray(A, dtype=float)
    t_end = np.log(1.0 / settle) / float(-np.max(np.linalg.eigvals((A + A.T) / 2).real))
    E0 = F_to - F_from
    return np.stack([F_to - propagate(A, E0, t) for t in np.linspace(0.0, t_end, n)])


def _pose_on(h: np.ndarray, pieces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Leader poses at arc offsets h (K,) <= 0 on P paths made of pieces (P, Q, 2) of (curvature, length)
    laid back from the leader (at the origin, heading +x), straight beyond the last: (x, y, theta) each (P, K)."""
    P, Q, _ = pieces.shape
    x = np.zeros((P, len(h)))
    y, th = np.zeros_like(x), np.zeros_like(x)
    start = np.zeros((P, 1))
    hh = h[None, :]
    for q in range(Q + 1):
        kappa = pieces[:, q, 0:1] if q < Q else np.zeros((P, 1))
        end = start - pieces[:, q, 1:2] if q < Q else np.full((P, 1), -np.inf)
        ds = np.clip(hh, end, start) - start  # <= 0: how far back into this piece the offset lies
        x, y, th = arc_pose(x, y, th, kappa, ds)
        start = end
    return x, y, th


def path_family(depth: float, kappa_max: float, max_turn: float) -> np.ndarray:
    """Pieces (P, 3, 2) of the leader paths checked: a straight of length s (s over the formation's depth),
    then one arc of curvature +/- kappa_max or half of it turning by max_turn / 2, max_turn or 2 max_turn
    (two corners in a row), or an S-bend (two opposite arcs of max_turn / 2 or max_turn each), then
    straight. Arcs never exceed what the leader may turn (``max_turn`` per corner)."""
    rows = []
    for s in np.linspace(0.0, max(depth, 1e-9), _STARTS):
        for frac in _KAPPA_FRACTIONS:
            for sign in (1.0, -1.0):
                k = sign * frac * kappa_max
                for turn in (0.5 * max_turn, max_turn, 2.0 * max_turn):
                    rows.append([(0.0, s), (k, turn / abs(k)), (0.0, 0.0)])
                for turn in (0.5 * max_turn, max_turn):
                    rows.append([(0.0, s), (k, turn / abs(k)), (-k, turn / abs(k))])
    rows.append([(0.0, 0.0), (0.0, 0.0), (0.0, 0.0)])  # straight
    return np.asarray(rows, dtype=float)


def curved_clearance(formations, kappa_max: float, max_turn: float = np.pi / 3) -> Clearance:
    """Closest approach of any two targets, and of any target and the leader, for every formation in
    ``formations`` ((M, N, 2) or a list of (N, 2)) on the paths of :func:`path_family` (module docstring):
    curvature up to ``kappa_max`` [1/m], turns of up to ``max_turn`` [rad] per corner."""
    Fs = np.asarray(formations, dtype=float)
    if Fs.ndim == 2:
        Fs = Fs[None]
    M, N, _ = Fs.shape
    h = Fs[:, :, 0].ravel()
    pieces = path_family(float(-np.min(h)), float(kappa_max), float(max_turn))
    x, y, th = _pose_on(h, pieces)  # (P, M*N)
    l = Fs[:, :, 1].ravel()[None, :]
    xy = np.stack([x - l * np.sin(th), y + l * np.cos(th)], -1).reshape(len(pieces), M, N, 2)  # eq. (2)
    pts = np.concatenate([xy, np.zeros((len(pieces), M, 1, 2))], axis=2)  # the leader is the last point
    iu, ju = np.triu_indices(N + 1, 1)
    gaps = np.linalg.norm(pts[:, :, iu] - pts[:, :, ju], axis=-1)  # (P, M, pairs)
    p, m, q = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
    i, j = int(iu[q]), int(ju[q])
    return Clearance(float(gaps[p, m, q]), (i, -1 if j == N else j), Fs[m].copy(), pieces[p].copy())


def scenario_formations(formations: dict, matrices: dict) -> np.ndarray:
    """Every formation a scenario's targets can take: its fixed formations and samples of each
    reconfiguration's exact trajectory, (M, N, 2)."""
    parts = [np.asarray(F, dtype=float)[None] for F in formations.values()]
    for (a, b), A in matrices.items():
        parts.append(sfr_samples(A, formations[a], formations[b]))
    return np.concatenate(parts)
