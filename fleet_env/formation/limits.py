"""Leader constraints that keep every follower's target attainable, Sec. V-C, eq. (21)-(30) (SPEC 4).

Targets must satisfy eq. (21) |v_Ti| <= v_max and eq. (22) |v_Ti / omega_Ti| >= r_c_min. With
l_m = max |l_i| over the current and the requested formation:

* eq. (28)/(30): the leader's turning radius must stay >= r_cL_min = r_c_min + l_m;
* eq. (27)/(29): the paper prints v_L_max = v_max (1 - l_m / r_c_min)^-1. That sign is a slip: on a turn the
  outer target runs at v_L (1 + l_m kappa), so the bound the derivation supports is
  **v_L_max = v_max / (1 + l_m / r_c_min)** (used here as ``v_max``). Using r_cL_min consistently gives
  the tighter-but-less-conservative ``v_max_tight = v_max (r_c_min + l_m) / (r_c_min + 2 l_m)``; the
  printed value is kept as ``v_max_paper`` for reference only (it lets the outer target exceed v_max).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fleet_env._jit import flat_args, kernel
from fleet_env.formation.shapes import as_formation


class LeaderLimits(NamedTuple):
    """Bounds on the leader's motion for a formation (or a reconfiguration between formations). A named
    tuple: the leader rebuilds it at every step of a reconfiguration.

    Attributes:
        v_max: corrected eq. (29), v_max / (1 + l_m / r_c_min) [m/s].
        r_c_min: eq. (30), r_c_min + l_m [m].
        l_m: largest lateral offset |l_i| [m].
        v_max_tight: v_max (r_c_min + l_m) / (r_c_min + 2 l_m) [m/s], valid together with ``r_c_min``.
        v_max_paper: eq. (29) as printed (inf when l_m >= r_c_min), for comparison only.
    """

    v_max: float
    r_c_min: float
    l_m: float
    v_max_tight: float
    v_max_paper: float

    @property
    def kappa_max(self) -> float:
        """Largest leader curvature [1/m] = 1 / r_cL_min."""
        return 1.0 / self.r_c_min


def _formations(F) -> np.ndarray:
    if isinstance(F, (list, tuple)) and F and np.ndim(F[0]) == 2:
        return np.concatenate([as_formation(f, f"formation[{k}]") for k, f in enumerate(F)])
    return as_formation(F)


def _check(v_max: float, r_c_min: float) -> None:
    if not (math.isfinite(v_max) and v_max > 0):
        raise ValueError(f"v_max must be positive, got {v_max!r}")
    if not (math.isfinite(r_c_min) and r_c_min > 0):
        raise ValueError(f"r_c_min must be positive, got {r_c_min!r}")


def leader_limits(F, v_max: float, r_c_min: float) -> LeaderLimits:
    """Eq. (29) (corrected) and eq. (30) for formation ``F`` (N, 2), or a list of formations (current and
    requested, during a reconfiguration): l_m is taken over all of them."""
    _check(v_max, r_c_min)
    return limits_for_offset(float(np.max(np.abs(_formations(F)[:, 1]))), v_max, r_c_min)


def limits_for_offset(l_m: float, v_max: float, r_c_min: float) -> LeaderLimits:
    """:func:`leader_limits` from the largest lateral offset l_m [m] (no argument checks: the hot path)."""
    paper = v_max / (1.0 - l_m / r_c_min) if l_m < r_c_min else math.inf
    return LeaderLimits(
        v_max=v_max / (1.0 + l_m / r_c_min),
        r_c_min=r_c_min + l_m,
        l_m=l_m,
        v_max_tight=v_max * (r_c_min + l_m) / (r_c_min + 2.0 * l_m),
        v_max_paper=paper,
    )


def leader_speed_bound(F, kappa: float, v_max: float, formation_rate=None) -> float:
    """Curvature-aware instantaneous bound on v_L from eq. (21) with the targets' velocities (3)-(4).

    Target i moves at (v_L + h_i')(1 - l_i kappa) along its heading and l_i' sideways, so
    |v_Ti| <= v_max holds for every i when
    ``v_L <= min_i [ sqrt(v_max^2 - l_i'^2) / |1 - l_i kappa| - h_i' ]`` (clipped at 0).
    With a constant formation on a straight path this is just v_max.
    """
    _check(v_max, 1.0)
    F = as_formation(F)
    rate = np.zeros_like(F) if formation_rate is None else np.asarray(formation_rate, dtype=float)
    if rate.shape != F.shape or not np.all(np.isfinite(rate)):
        raise ValueError(f"formation_rate must be a finite array of shape {F.shape}")
    if not math.isfinite(kappa):
        raise ValueError(f"kappa must be finite, got {kappa!r}")
    return float(speed_bound(F[:, 1], rate, [kappa], v_max))


def speed_bound(l, rate, kappas, v_max: float):
    """:func:`leader_speed_bound` for many formations at once: lateral offsets ``l`` (..., N), rates
    (..., N, 2) and curvatures ``kappas`` (..., C) (the bound holds for all of them: the minimum); returns
    (...). No argument checks (the hot path). A target on the turn's centre (1 - l kappa = 0) sets no
    speed bound (:func:`_speed_bounds`)."""
    l, rate = np.asarray(l, dtype=float), np.asarray(rate, dtype=float)
    n = np.broadcast_shapes(l.shape[-1:], rate.shape[-2:-1])[0]  # (the targets' axis may broadcast too)
    if l.shape[-1] != n or rate.shape[-2] != n:
        l, rate = np.broadcast_to(l, l.shape[:-1] + (n,)), np.broadcast_to(rate, rate.shape[:-2] + (n, 2))
    shape, (l, rate, kappas) = flat_args((l, rate, kappas), (1, 2, 1))
    out = np.empty(shape)
    _speed_bounds(l, rate, kappas, float(v_max), out.reshape(-1))
    return out if out.ndim else float(out)


@kernel
def _speed_bounds(l, rate, kappas, v_max, out):
    """Eq. (21) with the targets' velocities (3)-(4) for each formation j (:func:`leader_speed_bound`):
    out[j] = max(0, min over targets i and curvatures kappa of sqrt(v_max^2 - l_i'^2) / max(|1 - l_i
    kappa|, 1e-12) - h_i'), for offsets l (n, N), rates (n, N, 2) (h', l') and curvatures (n, C)."""
    for j in range(len(out)):
        best = math.inf
        for i in range(l.shape[1]):
            lateral = math.sqrt(max(v_max * v_max - rate[j, i, 1] * rate[j, i, 1], 0.0))
            for k in range(kappas.shape[1]):
                best = min(best, lateral / max(abs(1.0 - l[j, i] * kappas[j, k]), 1e-12) - rate[j, i, 0])
        out[j] = max(best, 0.0)


def leader_curvature_bound(F, r_c_min: float) -> tuple[float, float]:
    """Largest leader curvature to the left (kappa > 0) and to the right (magnitude) that keeps every
    target's turning radius |1/kappa - l_i| >= r_c_min (eq. (22), (26)): ``(kappa_left, kappa_right)``.

    The binding targets are the innermost: max l_i on a left turn, min l_i on a right one; both are at
    least 1 / r_cL_min of eq. (30).
    """
    _check(1.0, r_c_min)
    l = _formations(F)[:, 1]
    return 1.0 / (r_c_min + max(0.0, float(l.max()))), 1.0 / (r_c_min + max(0.0, float(-l.min())))
