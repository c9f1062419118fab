"""Formation shapes as data, SPEC 2.

A formation of N followers is an array ``F`` of shape (N, 2): row ``i`` is ``f_i = (h_i, l_i)`` with
``h_i`` the curvilinear distance [m] along the leader's past trajectory (h_i <= 0: behind the leader) and
``l_i`` the lateral offset [m] (l_i > 0: left of the leader's heading).

The generators below are parametrised by N and the spacing; they return plain float arrays.
"""

from __future__ import annotations

import numpy as np

#: Paper experiment formations, Sec. VI-B.
PAPER_TRIANGLE = np.array([[-5.0, -3.0], [-5.0, 3.0]])  # F^i
PAPER_LINE = np.array([[-5.0, 0.0], [-10.0, 0.0]])  # F^n


def as_formation(F, name: str = "formation", n: int | None = None) -> np.ndarray:
    """Validate and copy a formation: finite float array of shape (N, 2) with every h_i <= 0.

    Raises ValueError naming ``name`` (and the offending row) otherwise.
    """
    try:
        arr = np.array(F, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of (h, l) rows: {exc}") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1:
        raise ValueError(f"{name} must have shape (N, 2) of (h, l) rows, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} must have {n} rows (one per follower), got {arr.shape[0]}")
    bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
    if len(bad):
        raise ValueError(f"{name} has a non-finite (NaN or inf) entry in row {int(bad[0])}: {arr[bad[0]].tolist()}")
    ahead = np.flatnonzero(arr[:, 0] > 0.0)
    if len(ahead):
        raise ValueError(
            f"{name} row {int(ahead[0])} has h = {arr[ahead[0], 0]} > 0: targets lie on the leader's past "
            "trajectory (h <= 0)"
        )
    return arr


def _check(n: int, spacing: float, lateral: float | None = None) -> None:
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n (number of followers) must be a positive integer, got {n!r}")
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be positive, got {spacing!r}")
    if lateral is not None and not (np.isfinite(lateral) and lateral > 0):
        raise ValueError(f"lateral spacing must be positive, got {lateral!r}")


def line(n: int, spacing: float = 5.0) -> np.ndarray:
    """Column behind the leader: f_k = (-(k+1) spacing, 0). ``line(2, 5)`` is the paper's F^n."""
    _check(n, spacing)
    return np.stack([-spacing * np.arange(1, n + 1), np.zeros(n)], axis=1)


def triangle(n: int, spacing: float = 5.0, lateral: float = 3.0) -> np.ndarray:
    """Wedge (V) behind the leader: pairs at (-k spacing, -/+ k lateral), right side first.

    With an odd N the last follower sits on the right arm. ``triangle(2, 5, 3)`` is the paper's F^i.
    """
    _check(n, spacing, lateral)
    rows = []
    for i in range(n):
        k = i // 2 + 1
        side = -1.0 if i % 2 == 0 else 1.0
        rows.append((-k * spacing, side * k * lateral))
    return np.asarray(rows, dtype=float)


wedge = triangle


def echelon(n: int, spacing: float = 5.0, lateral: float = 3.0, side: str = "right") -> np.ndarray:
    """Diagonal echelon: f_k = (-(k+1) spacing, -/+ (k+1) lateral) on the given ``side`` ("right"/"left")."""
    _check(n, spacing, lateral)
    if side not in ("right", "left"):
        raise ValueError(f"side must be 'right' or 'left', got {side!r}")
    sign = -1.0 if side == "right" else 1.0
    k = np.arange(1, n + 1)
    return np.stack([-spacing * k, sign * lateral * k], axis=1)


def diamond(n: int, spacing: float = 5.0, lateral: float = 3.0) -> np.ndarray:
    """Chain of diamonds with the leader at the front vertex.

    Rows alternate between a pair at (-k spacing, -/+ lateral) and a single follower on the axis at
    (-(k+1) spacing, 0); ``diamond(3)`` is the classic four-vehicle diamond.
    """
    _check(n, spacing, lateral)
    rows: list[tuple[float, float]] = []
    k = 1
    while len(rows) < n:
        if k % 2 == 1:
            rows.extend([(-k * spacing, -lateral), (-k * spacing, lateral)])
        else:
            rows.append((-k * spacing, 0.0))
        k += 1
    return np.asarray(rows[:n], dtype=float)


def from_offsets(offsets) -> np.ndarray:
    """A formation from an arbitrary list of (h_i, l_i) pairs (validated)."""
    return as_formation(offsets, "offsets")


SHAPES = {"triangle": triangle, "wedge": triangle, "line": line, "echelon": echelon, "diamond": diamond}


def make(shape: str, n: int, **kwargs) -> np.ndarray:
    """Formation by name (``triangle``/``wedge``, ``line``, ``echelon``, ``diamond``) for ``n`` followers."""
    if shape not in SHAPES:
        raise ValueError(f"unknown formation shape {shape!r}; valid shapes: {sorted(SHAPES)}")
    return SHAPES[shape](n, **kwargs)


def pairwise_distances(F) -> np.ndarray:
    """Inter-target distances (N, N) in formation coordinates, |f_i - f_j| (eq. (11))."""
    F = np.asarray(F, dtype=float)
    d = F[:, None, :] - F[None, :, :]
    return np.sqrt(np.einsum("ijk,ijk->ij", d, d))


def min_pair(F) -> tuple[float, tuple[int, int]]:
    """Smallest inter-target distance and its pair (i < j); (inf, (-1, -1)) for N = 1."""
    d = pairwise_distances(F)
    n = len(d)
    if n < 2:
        return float("inf"), (-1, -1)
    iu = np.triu_indices(n, 1)
    k = int(np.argmin(d[iu]))
    return float(d[iu][k]), (int(iu[0][k]), int(iu[1][k]))
