"""The SFR's clock: how far a reconfiguration advances per metre the leader drives (SPEC 3, eq. (7), (22)).

Eq. (7) runs on a scaled clock, E' = sigma A E (:class:`fleet_env.formation.Reconfiguration`): the formation
follows its certified path in formation coordinates, only its timing changes. A car cannot move sideways,
so what a follower can track depends on the *distance* over which its target changes lane, not the time:
here the SFR's clock advances by ``lam`` seconds of eq. (7) per metre the leader drives (sigma = lam v_L).
Along the leader's arc length s_L every target then traces a curve fixed by the leader's path and lam(s_L)
alone, whatever the leader's speed does, and its curvature is known exactly
(:func:`target_curvature`). The clock keeps that curvature within eq. (22)'s 1 / r_c_min divided by the
scenario's ``steering_margin`` for every target, on every layout (a choice where the paper is silent: it
bounds eq. (22) for a constant formation only):

* lam follows a goal through a critically damped second-order filter in arc length (bandwidth
  ``SPATIAL_BANDWIDTH`` per metre), from lam = lam' = 0, so the targets' velocities never step;
* the goal is the smallest of: the time scale that keeps every rate within ``RATE_FRACTION`` of the
  scenario's ``max_rate`` (at most ``SIGMA_MAX``, which lets eq. (7)'s slow tail run faster), per metre at
  the leader's speed (at least ``SPEED_FLOOR``); the largest lam whose targets turn at most
  ``GOAL_SHARE`` of the bound with lam constant, where they are and ``GOAL_AHEAD`` further along their
  way (on the path the leader has driven): the clock slows before a target runs into a turn, not in it;
* each step lam' is then projected onto the interval that keeps every target's curvature within the bound
  (the curvature is affine in lam': the rest of the bound is for changing lam);
* hard bounds: lam <= SIGMA_MAX / max(v_L, SPEED_FLOOR), the goal's own ceiling (in eq. (7)'s tail the
  rates are tiny, and the lam' that holds a curvature there is huge); every rate within ``max_rate`` (the
  design bound); every target moving forward at least ``FORWARD`` times the leader's along-path speed,
  1 + lam h_i' >= FORWARD.

While the leader turns at its limit the inner target already uses the bound: the reconfiguration then
pauses (lam falls to 0) and goes on after the turn.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from fleet_env._jit import flat_args, kernel

SPATIAL_BANDWIDTH = 1.0  # [1/m] of the clock's filter in arc length (95 % of a change in 4.7 m)
SIGMA_MAX = 10.0  # the SFR's clock runs at most this much faster than eq. (7)'s (its slow tail)
RATE_FRACTION = 0.5  # the goal keeps formation rates within this share of the scenario's max_rate
SPEED_FLOOR = 0.3  # [m/s] a time goal becomes a goal per metre at the leader's speed, at least this
GOAL_SHARE = 0.8  # the goal turns the targets at most this share of the curvature bound
FORWARD = 0.25  # every target slides along the path at least this share of the leader's speed
GOAL_AHEAD = (1.0, 2.0, 3.0, 4.0, 5.0)  # [m] the goal holds for the path this far along each target's way
_GRID = np.geomspace(1e-3, 30.0, 96)  # [s/m] the lam values the goal is chosen from


def target_curvature(lam, lam_s, rate, rate2, l, kappa, dkappa):
    """The curvature omega_Ti / v_Ti [1/m] of each target's path while the formation changes, eq. (22)'s
    quantity, exactly: the target at arc length s_L + h_i of the leader's path, offset l_i (eq. (2)),
    with h_i, l_i moving at d f / d s_L = lam f_tau, where f_tau = -A E and f_tau_tau = A f_tau are
    eq. (7)'s unscaled rate and its derivative (``rate``, ``rate2``, (..., N, 2)), lam [s/m] the clock
    and ``lam_s`` its change per metre. ``kappa``, ``dkappa``: the path's curvature and its change per
    metre at each target. With u = (1 + lam h_tau)(1 - l kappa), w = lam l_tau (the target's velocity
    along and across the path per metre of the leader's travel), p = 1 + lam h_tau:
    kappa_T = (u w_s - w u_s + p kappa (u^2 + w^2)) / (u^2 + w^2)^(3/2); with lam = 0 this is eq. (3)-(4)'s
    kappa / (1 - l kappa). It does not depend on the leader's speed, and it is affine in lam_s. Arrays
    broadcast together; the kernel :func:`_curvature` computes each element."""
    rate, rate2 = np.asarray(rate, dtype=float), np.asarray(rate2, dtype=float)
    shape, args = flat_args((lam, lam_s, rate[..., 0], rate[..., 1], rate2[..., 0], rate2[..., 1], l, kappa, dkappa))
    out = np.empty(shape)
    _curvature_all(*args, out.reshape(-1))
    return out


@kernel
def _curvature(lam, lam_s, H1, L1, H2, L2, l, kappa, dkappa):
    """:func:`target_curvature` of one target (eq. (22) with eq. (2)-(4), (7)): h_tau, l_tau = ``H1``,
    ``L1``; h_tau_tau, l_tau_tau = ``H2``, ``L2``."""
    p = 1.0 + lam * H1
    g = 1.0 - l * kappa
    u, w = p * g, lam * L1
    u_s = (lam_s * H1 + lam * lam * H2) * g - p * (lam * L1 * kappa + l * dkappa * p)
    w_s = lam_s * L1 + lam * lam * L2
    n2 = u * u + w * w
    return (u * w_s - w * u_s + p * kappa * n2) / (n2 * math.sqrt(n2))


@kernel
def _curvature_all(lam, lam_s, H1, L1, H2, L2, l, kappa, dkappa, out):
    """:func:`_curvature` of every element of the flat arrays into ``out``."""
    for i in range(len(out)):
        out[i] = _curvature(lam[i], lam_s[i], H1[i], L1[i], H2[i], L2[i], l[i], kappa[i], dkappa[i])


class TimeScale:
    """One reconfiguration's clock (the module docstring): lam [s/m] and lam' [s/m^2], and the time scale
    they give the SFR, sigma = lam v_L and sigma' = lam' v_L^2 (the leader's own acceleration left out:
    it moves a target along its fixed curve, and cancels in its yaw rate omega_T = kappa_T v_T).
    ``kappa_limit``: the targets' curvature bound [1/m], 1 / (steering_margin r_c_min)."""

    def __init__(self, max_rate: float, kappa_limit: float):
        self.max_rate, self.kappa_limit = float(max_rate), float(kappa_limit)
        self.lam, self.lam_rate = 0.0, 0.0
        self.sigma, self.rate = 0.0, 0.0

    def step(self, dt: float, sfr, v_leader: float, kappa=None, dkappa=None) -> tuple[float, float]:
        """Advance by ``dt`` [s] for the Reconfiguration ``sfr`` whose leader drives at ``v_leader`` [m/s],
        the path's curvature (and its change per metre) at its targets ``kappa``, ``dkappa`` (N,) (None: a
        straight path): :func:`step_scales` with this one; returns (sigma, sigma')."""
        n = len(sfr.A)
        zero = np.zeros(n)
        k, dk = (zero if a is None else np.asarray(a, dtype=float) for a in (kappa, dkappa))
        step_scales([self], dt, sfr.unscaled_rate[None], sfr.A[None], sfr.formation[None, :, 1], k[None], dk[None], np.array([float(v_leader)]))
        return self.sigma, self.rate


def step_scales(scales, dt: float, rate, A, l, kappa, dkappa, v_leader, kappa_ahead=None) -> None:
    """Advance each TimeScale of ``scales`` by ``dt`` [s] at once: their SFRs' unscaled rates f_tau (k, N, 2),
    matrices A (k, N, N), lateral offsets l (k, N), the leader path's curvature and its change per metre
    at the targets (k, N), the leaders' speeds (k,) and the path's curvature at ``GOAL_AHEAD`` along each
    target's way (k, N, len(GOAL_AHEAD)), or None (a straight path ahead): the kernel :func:`_advance`."""
    rate = np.asarray(rate, dtype=float)
    rate2 = np.matmul(np.asarray(A, dtype=float), rate)  # f_tau_tau = A f_tau
    k, n = rate.shape[:2]
    H1, L1, H2, L2 = (np.ascontiguousarray(a) for a in (rate[..., 0], rate[..., 1], rate2[..., 0], rate2[..., 1]))
    l, kappa, dkappa = (np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=float), (k, n))) for a in (l, kappa, dkappa))
    ahead = np.zeros((k, n, 0)) if kappa_ahead is None else np.ascontiguousarray(kappa_ahead, dtype=float)
    state = np.array([[sc.lam, sc.lam_rate, sc.max_rate, sc.kappa_limit] for sc in scales]).reshape(k, 4)
    V = np.maximum(np.broadcast_to(np.asarray(v_leader, dtype=float), (k,)), 0.0)
    out = np.empty((k, 2))
    _advance(state, V, float(dt), H1, L1, H2, L2, l, kappa, dkappa, ahead, _GRID, out)
    for sc, (a, b), v in zip(scales, out.tolist(), V.tolist()):
        sc.lam, sc.lam_rate, sc.sigma, sc.rate = a, b, a * v, b * v * v


@kernel
def _advance(state, V, dt, H1, L1, H2, L2, l, kappa, dkappa, ahead, grid, out):
    """One step of ``dt`` of each clock r (the module docstring): ``state[r]`` = (lam, lam', max_rate, the
    curvature bound), its leader at speed ``V[r]`` >= 0, its targets' rates and path (k, N) and the path's
    curvature ahead (k, N, A); the new (lam, lam') into ``out[r]``."""
    w = SPATIAL_BANDWIDTH
    for r in range(len(V)):
        lam, lam_s, max_rate, limit = state[r, 0], state[r, 1], state[r, 2], state[r, 3]
        v = V[r]
        ds = v * dt
        fastest, back = 0.0, -math.inf
        for i in range(H1.shape[1]):
            fastest = max(fastest, abs(H1[r, i]), abs(L1[r, i]))
            back = max(back, -H1[r, i])
        still = fastest == 0.0
        time_goal = SIGMA_MAX if still else min(SIGMA_MAX, RATE_FRACTION * max_rate / fastest)
        goal = min(time_goal / max(v, SPEED_FLOOR), _curvature_goal(r, grid, H1, L1, H2, L2, l, kappa, dkappa, ahead, limit))
        lam_s = lam_s + (w * w * (goal - lam) - 2.0 * w * lam_s) * ds
        for _ in range(2):  # the interval at the lam it leads to (twice: lam moves with lam')
            lam_s = _projected(r, lam + lam_s * ds, lam_s, H1, L1, H2, L2, l, kappa, dkappa, limit)
        lam = lam + lam_s * ds
        hard = math.inf if still or v == 0.0 else max_rate / (fastest * v)  # the design bound itself
        hard = min(hard, SIGMA_MAX / max(v, SPEED_FLOOR))  # the goal's own ceiling
        if back > 0.0:
            hard = min(hard, (1.0 - FORWARD) / back)
        over, under = lam > hard, lam < 0.0
        if over:
            lam, lam_s = hard, min(lam_s, 0.0)
        if under:
            lam, lam_s = 0.0, max(lam_s, 0.0)
        out[r, 0], out[r, 1] = lam, lam_s


@kernel
def _curvature_goal(r, grid, H1, L1, H2, L2, l, kappa, dkappa, ahead, limit):
    """The goal's curvature part for clock r: the largest lam of ``grid`` (ascending) up to which every
    target, where it is and at each point ahead (``ahead`` (k, N, A), the path constant there), turns at
    most GOAL_SHARE of ``limit`` with lam constant (eq. (22), :func:`_curvature`) and slides forward at
    least 2 FORWARD (1 + lam h_tau); 0 where even the first does not."""
    n = len(grid)
    for i in range(H1.shape[1]):
        for j in range(ahead.shape[2] + 1):
            k_i = kappa[r, i] if j == 0 else ahead[r, i, j - 1]
            dk_i = dkappa[r, i] if j == 0 else 0.0
            for g in range(n):
                bent = _curvature(grid[g], 0.0, H1[r, i], L1[r, i], H2[r, i], L2[r, i], l[r, i], k_i, dk_i)
                if not (abs(bent) <= GOAL_SHARE * limit and 1.0 + grid[g] * H1[r, i] >= 2.0 * FORWARD):
                    n = g
                    break
    return grid[n - 1] if n > 0 else 0.0


@kernel
def _projected(r, lam, lam_s, H1, L1, H2, L2, l, kappa, dkappa, limit):
    """lam' of clock r moved into the interval where each of its targets' curvature at ``lam`` is within
    ``limit``; where no lam' serves every target, the middle of the intervals' gap (the least worst). Each
    curvature is affine in lam' (eq. (22), :func:`_curvature`), base + slope lam'; a target whose lateral
    rate is 0, or whose slope is 0 or not finite, sets no interval."""
    lo, hi = -math.inf, math.inf
    for i in range(H1.shape[1]):
        base = _curvature(lam, 0.0, H1[r, i], L1[r, i], H2[r, i], L2[r, i], l[r, i], kappa[r, i], dkappa[r, i])
        slope = _curvature(lam, 1.0, H1[r, i], L1[r, i], H2[r, i], L2[r, i], l[r, i], kappa[r, i], dkappa[r, i]) - base
        if slope == 0.0 or L1[r, i] == 0.0:
            continue
        a, b = (-limit - base) / slope, (limit - base) / slope
        if math.isfinite(a) and math.isfinite(b):
            lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
    return min(max(lam_s, lo), hi) if lo <= hi else 0.5 * (lo + hi)


def schedule(A, F_from, F_to, tol: float, max_rate: float, dt: float, v_leader: float, kappa_limit: float) -> tuple[float, float]:
    """(duration, settling time) [s] of a reconfiguration with matrix A from F_from to F_to under
    :class:`TimeScale`, its leader driving straight at ``v_leader``: until |E| <= ``tol`` and until
    |E| <= 5 % of |E0| (cached)."""
    A, F_from, F_to = (np.ascontiguousarray(a, dtype=float) for a in (A, F_from, F_to))
    return _schedule(A.tobytes(), len(A), F_from.tobytes(), F_to.tobytes(), float(tol), float(max_rate), float(dt), float(v_leader), float(kappa_limit))


@functools.lru_cache(maxsize=256)
def _schedule(a_bytes, n, from_bytes, to_bytes, tol, max_rate, dt, v_leader, kappa_limit) -> tuple[float, float]:
    from fleet_env.formation.sfr import Reconfiguration

    A = np.frombuffer(a_bytes, dtype=float).reshape(n, n)
    F_from, F_to = (np.frombuffer(b, dtype=float).reshape(n, -1) for b in (from_bytes, to_bytes))
    sfr = Reconfiguration(A, F_from, F_to, tol=tol, speed=0.0)
    scale = TimeScale(max_rate, kappa_limit)
    settle, limit = math.inf, 0.05 * sfr.error_norm
    while not sfr.done and sfr.elapsed < 3600.0:
        sfr.set_speed(*scale.step(dt, sfr, v_leader))
        sfr.step(dt)
        if settle == math.inf and sfr.error_norm <= limit:
            settle = sfr.elapsed
    return (sfr.elapsed if sfr.done else math.inf), min(settle, sfr.elapsed)
