"""Certifying and designing reconfiguration matrices (Sec. V-B, SPEC 3).

:func:`certify` evaluates the exact SFR trajectory f(t) = F^n - expm(A t) E0 in formation coordinates and
reports the closest approach of any two targets, the largest formation rate and the settling time.
:func:`design` searches the matrices of eq. (8) for one whose trajectory keeps every pair >= d_T_min, scaled
to a formation-rate bound, or raises :class:`InfeasibleReconfiguration` naming the pair that cannot be kept
apart.

Two facts shape the search:

* Scaling A by c > 0 only rescales time (E_cA(t) = E_A(c t)): the *paths* of the targets depend on A's
  shape, the rate and settling time on its scale. So the search runs on shape and the scale is fixed last,
  so that max rate = the bound.
* A acts identically on the h and l columns. If a column of E0 is zero, that coordinate never moves for any
  A; a pair whose frozen gap is below d_T_min and whose other coordinate must change sign is then provably
  infeasible (the paper's equal-h swap).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq, minimize, minimize_scalar

from fleet_env.formation.sfr import formation_rate, validate_matrix
from fleet_env.formation.shapes import as_formation


class InfeasibleReconfiguration(ValueError):
    """No matrix of the form (8) keeps ``pair`` apart by d_T_min (``distance`` = best closest approach)."""

    def __init__(self, message: str, pair: tuple[int, int], distance: float):
        super().__init__(message)
        self.pair = pair
        self.distance = distance


@dataclass(frozen=True)
class Certificate:
    """What the exact SFR trajectory does (formation coordinates).

    Attributes:
        min_distance: closest approach of any two targets over t >= 0 [m].
        pair: the pair (i, j), i < j, that reaches it; (i, -1) when it is target i and the leader.
        time: when [s].
        max_rate: largest formation rate component max_t,i (|h_i'|, |l_i'|) [m/s] (the paper bounds h_i'
            and l_i' each by the vehicle speed, Sec. V-B).
        max_speed: largest |f_i'| (Euclidean) [m/s].
        settling_time: first t at which |E(t)| <= ``settle_fraction`` |E(0)| [s] (|E| decreases strictly).
        safe: min_distance >= d_min.
        d_min: the bound checked [m].
    """

    min_distance: float
    pair: tuple[int, int]
    time: float
    max_rate: float
    max_speed: float
    settling_time: float
    safe: bool
    d_min: float


def _grid(A: np.ndarray, decay: float, resolution: float, n_min: int, n_max: int) -> tuple[float, int]:
    """Horizon T and grid size n for the exact trajectory of E' = A E.

    d|E|^2/dt = 2 E^T A E <= 2 max(a_i) |E|^2, so |E(t)| <= exp(max(a_i) t) |E0|: beyond
    T = ln(1 / decay) / min|a_i| every target is within ``decay`` |E0| of its final place. The step is at most
    ``resolution`` / rho(A) (rho = spectral radius, the fastest rate or rotation of the trajectory).
    """
    T = math.log(1.0 / decay) / float(-np.max(np.diag(A)))
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))
    n = int(np.clip(math.ceil(T * rho / resolution) + 1, n_min, n_max))
    return T, n


def _trajectory(A: np.ndarray, E0: np.ndarray, T: float, n: int):
    """E at t_k = k T / (n - 1), (n, N, 2), by exact repeated multiplication with expm(A dt) in blocks."""
    dt = T / (n - 1)
    block = 64
    phi = expm(A * dt)
    powers = [np.eye(len(A))]
    for _ in range(block - 1):
        powers.append(phi @ powers[-1])
    P = np.stack(powers)  # (block, N, N)
    jump = phi @ powers[-1]  # phi^block
    starts = [E0]
    for _ in range((n - 1) // block):
        starts.append(jump @ starts[-1])
    S = np.stack(starts)  # (m, N, 2)
    E = np.einsum("bij,mjk->mbik", P, S).reshape(-1, *E0.shape)[:n]
    return np.linspace(0.0, T, n), E


def _pair_gaps(F: np.ndarray, leader: bool):
    """Distances (..., P) of every target pair (i, j), i < j, and with ``leader`` of every target to the
    leader at f = (0, 0), listed as pair (i, -1)."""
    n = F.shape[-2]
    iu, ju = np.triu_indices(n, 1)
    diff = F[..., iu, :] - F[..., ju, :]
    gaps = np.sqrt(np.sum(diff * diff, axis=-1))
    if leader:
        gaps = np.concatenate([gaps, np.sqrt(np.sum(F * F, axis=-1))], axis=-1)
        iu = np.concatenate([iu, np.arange(n)])
        ju = np.concatenate([ju, np.full(n, -1)])
    return gaps, iu, ju


def _end_gap(F: np.ndarray, leader: bool) -> tuple[float, tuple[int, int]]:
    gaps, iu, ju = _pair_gaps(F, leader)
    if gaps.size == 0:
        return math.inf, (-1, -1)
    k = int(np.argmin(gaps))
    return float(gaps[k]), (int(iu[k]), int(ju[k]))


def _closest(A: np.ndarray, F_to: np.ndarray, E0: np.ndarray, leader: bool) -> float:
    """Grid-resolved closest approach over the exact trajectory [m] (for the search)."""
    if len(F_to) < 2 and not leader:
        return math.inf
    t, E = _trajectory(A, E0, *_grid(A, decay=1e-4, resolution=0.2, n_min=128, n_max=4096))
    gaps, _, _ = _pair_gaps(F_to[None] - E, leader)
    return float(gaps.min())


def certify(A, F_from, F_to, d_min: float, settle_fraction: float = 0.05, leader: bool = True) -> Certificate:
    """Certificate of the SFR from ``F_from`` to ``F_to`` with matrix ``A`` against ``d_min`` [m].

    The leader is a vehicle too: it sits at f = (0, 0) in formation coordinates, and with ``leader`` (the
    default) every target's distance to it counts as well (reported as pair (i, -1)).

    The trajectory is exact (expm); extrema are located on a fine time grid and refined with a bounded
    scalar search on the closed form, so they are exact to the refinement tolerance (~1e-10 s).
    """
    A = validate_matrix(A)
    F_from = as_formation(F_from, "F_from")
    F_to = as_formation(F_to, "F_to", n=len(F_from))
    if A.shape[0] != len(F_from):
        raise ValueError(f"A is {A.shape[0]}x{A.shape[0]} but the formations have {len(F_from)} targets")
    if not (math.isfinite(d_min) and d_min > 0):
        raise ValueError(f"d_min must be positive, got {d_min!r}")
    if not (0 < settle_fraction < 1):
        raise ValueError(f"settle_fraction must lie in (0, 1), got {settle_fraction!r}")
    E0 = F_to - F_from
    norm0 = float(np.linalg.norm(E0))
    if norm0 == 0.0:
        d, pair = _end_gap(F_to, leader)
        return Certificate(d, pair, 0.0, 0.0, 0.0, 0.0, d >= d_min, float(d_min))

    def E_at(t):
        return expm(A * t) @ E0

    t, E = _trajectory(A, E0, *_grid(A, decay=1e-7, resolution=0.02, n_min=2048, n_max=100_000))
    dt = t[1] - t[0]
    if len(F_to) > 1 or leader:
        gaps, iu, ju = _pair_gaps(F_to[None] - E, leader)
        kt, kp = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
        i, j, t_min = int(iu[kp]), int(ju[kp]), float(t[kt])

        def gap(tt):
            F = F_to - E_at(tt)
            return float(np.linalg.norm(F[i] - (F[j] if j >= 0 else 0.0)))

        res = minimize_scalar(gap, bounds=(max(0.0, t_min - dt), t_min + dt), method="bounded", options={"xatol": 1e-10})
        dist = float(gaps[kt, kp])
        if res.fun < dist:
            dist, t_min = float(res.fun), float(res.x)
    else:
        dist, (i, j), t_min = math.inf, (-1, -1), 0.0

    rates = np.abs(np.einsum("ij,tjk->tik", -A, E))  # (n, N, 2)
    k_rate = np.unravel_index(int(np.argmax(rates)), rates.shape)
    r_i, r_c = int(k_rate[1]), int(k_rate[2])

    def neg_rate(tt):
        return -abs(float(formation_rate(A, E_at(tt))[r_i, r_c]))

    t0 = float(t[k_rate[0]])
    res = minimize_scalar(neg_rate, bounds=(max(0.0, t0 - dt), t0 + dt), method="bounded", options={"xatol": 1e-10})
    max_rate = max(float(rates.max()), -float(res.fun))
    speeds = np.linalg.norm(np.einsum("ij,tjk->tik", -A, E), axis=2)
    max_speed = float(speeds.max())

    target = settle_fraction * norm0
    norms = np.linalg.norm(E.reshape(len(t), -1), axis=1)
    k = int(np.argmax(norms <= target))
    settling = brentq(lambda tt: float(np.linalg.norm(E_at(tt))) - target, t[k - 1], t[k], xtol=1e-10)
    return Certificate(
        min_distance=float(dist),
        pair=(i, j),
        time=float(t_min),
        max_rate=max_rate,
        max_speed=max_speed,
        settling_time=float(settling),
        safe=bool(dist >= d_min),
        d_min=float(d_min),
    )


def _frozen_coordinate_proof(F_from, F_to, d_min):
    """Pairs that no A of form (8) can keep apart because one coordinate of E0 is zero for all targets."""
    E0 = F_to - F_from
    n = len(F_from)
    for frozen in (0, 1):
        if np.any(E0[:, frozen] != 0.0):
            continue
        moving = 1 - frozen
        for i in range(n):
            for j in range(i + 1, n):
                gap = abs(F_from[i, frozen] - F_from[j, frozen])
                a, b = F_from[i, moving] - F_from[j, moving], F_to[i, moving] - F_to[j, moving]
                if gap < d_min and a * b <= 0.0:
                    return (i, j), gap, ("h", "l")[frozen]
    return None


_P_DIAG = 2.0  # log |a_i| in [-2, 2]: diagonal ratios up to e^4
_P_SKEW = 3.0  # a_ij in [-3, 3] (the unit diagonal's scale)


def _shape_matrix(p: np.ndarray, n: int) -> np.ndarray:
    """A of unit scale from parameters: a_i = -exp(p_i), a_ij = p_{n+k} for the upper pairs."""
    A = np.diag(-np.exp(p[:n]))
    iu = np.triu_indices(n, 1)
    A[iu] = p[n:]
    A[(iu[1], iu[0])] = -p[n:]
    return A + 0.0  # no negative zeros


def design(
    F_from,
    F_to,
    d_min: float,
    max_rate: float,
    *,
    samples: int = 400,
    restarts: int = 4,
    margin: float = 0.02,
    seed: int = 0,
    leader: bool = True,
):
    """Find a reconfiguration matrix A (eq. (8)) safe for d_min, scaled so the max rate equals ``max_rate``.

    Args:
        F_from, F_to: (N, 2) formations.
        d_min: authorised minimum inter-target distance d_T_min [m].
        max_rate: bound on every |h_i'| and |l_i'| [m/s] (keep it well below v_max, Sec. V-B).
        samples: random matrix shapes tried by the global search (seeded by ``seed``: deterministic).
        restarts: local (Nelder-Mead) refinements started from the best samples.
        leader: keep every target d_min from the leader (at f = (0, 0)) too, as :func:`certify` does.
        margin: relative safety margin aimed for (min distance >= d_min (1 + margin)); a matrix that clears
            d_min without it is still accepted when the search finds nothing better.

    Returns:
        ``(A, certificate)`` with ``certificate.safe`` true.

    Raises:
        InfeasibleReconfiguration: naming the pair that cannot be kept apart (an end formation already closer
            than d_min, a proven frozen-coordinate crossing such as two targets swapping sides at equal h,
            or no matrix found by the search).
    """
    F_from = as_formation(F_from, "F_from")
    F_to = as_formation(F_to, "F_to", n=len(F_from))
    if not (math.isfinite(d_min) and d_min > 0):
        raise ValueError(f"d_min must be positive, got {d_min!r}")
    if not (math.isfinite(max_rate) and max_rate > 0):
        raise ValueError(f"max_rate must be positive, got {max_rate!r}")
    n = len(F_from)
    for name, F in (("F_from", F_from), ("F_to", F_to)):
        d, pair = _end_gap(F, leader)
        if d < d_min:
            raise InfeasibleReconfiguration(
                f"targets {pair} of {name} are {d:.3f} m apart, below d_min = {d_min} m", pair, d
            )
    E0 = F_to - F_from
    if not np.any(E0):
        A = -max_rate * np.eye(n)
        return A, certify(A, F_from, F_to, d_min, leader=leader)
    proof = _frozen_coordinate_proof(F_from, F_to, d_min)
    if proof is not None:
        pair, gap, coord = proof
        raise InfeasibleReconfiguration(
            f"targets {pair} cannot be kept {d_min} m apart by any reconfiguration matrix: every target's "
            f"{coord}-error is zero, so their {coord}-gap stays {gap:.3f} m while the other coordinate must "
            "change sign (the paths cross)",
            pair,
            gap,
        )

    goal = d_min * (1.0 + margin)
    n_par = n + n * (n - 1) // 2

    def score(p):
        return _closest(_shape_matrix(p, n), F_to, E0, leader)

    bound = np.concatenate([np.full(n, _P_DIAG), np.full(n_par - n, _P_SKEW)])

    def clip(p):
        return np.clip(p, -bound, bound)

    def objective(p):
        # capped at the goal: among safe shapes prefer the ones closest to a uniform A (short detours)
        return -min(score(clip(p)), goal) + 1e-4 * float(np.mean(p * p))

    best_p, best = np.zeros(n_par), score(np.zeros(n_par))
    if n > 1 and best < goal:  # one target moves on a straight line whatever A is
        # global: seeded random shapes; local: Nelder-Mead from the best few
        rng = np.random.default_rng(seed)
        cands = np.concatenate(
            [rng.uniform(-_P_DIAG, _P_DIAG, (samples, n)), rng.uniform(-_P_SKEW, _P_SKEW, (samples, n_par - n))], axis=1
        )
        scores = np.array([score(p) for p in cands])
        order = np.argsort(-scores)[:restarts]
        if scores[order[0]] > best:
            best_p, best = cands[order[0]], float(scores[order[0]])
        for p0 in cands[order]:
            if best >= goal:
                break
            res = minimize(objective, p0, method="Nelder-Mead", options={"maxfev": 100 * n_par, "xatol": 1e-4, "fatol": 1e-7})
            p = clip(res.x)
            sc = score(p)
            if sc > best:
                best_p, best = p, sc
    A = _shape_matrix(best_p, n)
    cert = certify(A, F_from, F_to, d_min, leader=leader)
    A = A * (max_rate / cert.max_rate)
    cert = certify(A, F_from, F_to, d_min, leader=leader)
    if not cert.safe:
        raise InfeasibleReconfiguration(
            f"no reconfiguration matrix found that keeps targets {cert.pair} {d_min} m apart "
            f"(best closest approach {cert.min_distance:.3f} m)",
            cert.pair,
            cert.min_distance,
        )
    return A, cert
