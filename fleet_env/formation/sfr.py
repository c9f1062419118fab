"""Strategy for Formation Reconfiguration (SFR), Sec. V-A/V-B, eq. (5)-(18) (SPEC 3).

Error to the new formation, eq. (5): ``e_fi = f_i^n - f_i(t)``, stacked as E (N x 2). Dynamics, eq. (7):
``E' = A E`` with the reconfiguration matrix A of eq. (8): a_i < 0 on the diagonal, skew-symmetric
off-diagonal. Its symmetric part is diag(a_i), so A is negative definite and V = 1/2 |E|^2 decreases
(eq. (9)-(10)). A acts on the follower index and identically on the h and l columns.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.linalg import expm

from fleet_env.formation.shapes import as_formation

#: The paper's matrix for the experiment, eq. (31) (d_T_min = 2.0 m, v_max = 2.5 m/s).
PAPER_A = np.array([[-0.114, 0.018], [-0.018, -0.143]])


def reconfiguration_matrix(diagonal, upper=None) -> np.ndarray:
    """Eq. (8) from its free entries: ``diagonal`` = (a_1..a_N), ``upper`` = {(i, j): a_ij} for i < j
    (or an (N, N) array whose strict upper triangle is used). a_ji = -a_ij."""
    d = np.asarray(diagonal, dtype=float)
    n = d.size
    A = np.diag(d)
    if upper is not None:
        if isinstance(upper, dict):
            for (i, j), val in upper.items():
                if not (0 <= i < j < n):
                    raise ValueError(f"upper entry ({i}, {j}) must have 0 <= i < j < {n}")
                A[i, j], A[j, i] = val, -val
        else:
            U = np.triu(np.asarray(upper, dtype=float), 1)
            A = A + U - U.T
    return validate_matrix(A)


def validate_matrix(A, name: str = "A") -> np.ndarray:
    """Check eq. (8): square, finite, a_i < 0, a_ji = -a_ij. Returns a float copy; ValueError otherwise."""
    try:
        A = np.array(A, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a square numeric matrix: {exc}") from None
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] < 1:
        raise ValueError(f"{name} must be a square (N, N) matrix, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"{name} has non-finite entries")
    diag = np.diag(A)
    bad = np.flatnonzero(diag >= 0)
    if len(bad):
        i = int(bad[0])
        raise ValueError(f"{name}: diagonal a_{i + 1} = {diag[i]} must be < 0 (eq. (8))")
    off = A - np.diag(diag)
    skew_err = np.abs(off + off.T)
    if np.any(skew_err > 1e-12 * max(1.0, np.abs(A).max())):
        i, j = np.unravel_index(int(np.argmax(skew_err)), skew_err.shape)
        raise ValueError(
            f"{name} off-diagonal must be skew-symmetric (a_ji = -a_ij, eq. (8)): "
            f"a_{i + 1}{j + 1} = {A[i, j]}, a_{j + 1}{i + 1} = {A[j, i]}"
        )
    return A


def formation_error(F_to, F) -> np.ndarray:
    """Eq. (5): E = F^n - F(t), (N, 2)."""
    return np.asarray(F_to, dtype=float) - np.asarray(F, dtype=float)


@functools.lru_cache(maxsize=512)
def _transition(a_bytes: bytes, n: int, dt: float) -> np.ndarray:
    """expm(A dt) for the matrix whose float64 bytes are ``a_bytes``, computed once per process: scipy's
    expm solves with LAPACK, whose OpenBLAS worker threads then spin for ~0.1 s (measured here: the
    process used two cores for the first ~300 steps of every reconfiguration until this cache)."""
    phi = expm(np.frombuffer(a_bytes, dtype=float).reshape(n, n) * dt)
    phi.setflags(write=False)
    return phi


def propagate(A, E, t: float) -> np.ndarray:
    """Exact solution of eq. (7): E(t0 + t) = expm(A t) E(t0)."""
    return expm(np.asarray(A, dtype=float) * t) @ np.asarray(E, dtype=float)


def formation_rate(A, E) -> np.ndarray:
    """Formation rate f' = -E' = -A E (eq. (19)-(20)), (N, 2) rows (h_i', l_i') [m/s]."""
    return -np.asarray(A, dtype=float) @ np.asarray(E, dtype=float)


def lyapunov(E) -> float:
    """Eq. (9): V = 1/2 e_f^T e_f."""
    E = np.asarray(E, dtype=float)
    return 0.5 * float(np.sum(E * E))


def lyapunov_rate(A, E) -> float:
    """Eq. (10): V' = e_f^T A e_f (summed over the h and l columns); < 0 for E != 0."""
    E = np.asarray(E, dtype=float)
    return float(np.sum(E * (np.asarray(A, dtype=float) @ E)))


def pair_coefficient(A, i: int = 0, j: int = 1) -> float:
    """m_ij = (a_i - a_j + 2 a_ij) / (a_j - a_ij), defined after eq. (15) for the pair (i, j)."""
    A = np.asarray(A, dtype=float)
    return float((A[i, i] - A[j, j] + 2.0 * A[i, j]) / (A[j, j] - A[i, j]))


def pair_condition(A, E, F_to, d_min: float, i: int = 0, j: int = 1) -> tuple[bool, float]:
    """Eq. (18): |m_ij e_fi + e^n_fij| >= d_T_min, with e^n_fij = f_i^n - f_j^n.

    Returns ``(holds, lhs)``. Derived in the paper for N = 2 (the pair's own subsystem). It is a
    *necessary* condition only, not a safety test: with the Fig. 9 gains and d_T_min = 0.95 m it holds
    (1.80 m) while the targets' true minimum distance along the exact trajectory is 0.894 m. The exact test
    is :func:`fleet_env.formation.certify`.
    """
    m = pair_coefficient(A, i, j)
    E = np.asarray(E, dtype=float)
    F_to = np.asarray(F_to, dtype=float)
    lhs = float(np.linalg.norm(m * E[i] + (F_to[i] - F_to[j])))
    return lhs >= d_min, lhs


class Reconfiguration:
    """A running SFR: moves the formation from its current value to ``F_to`` with E' = A E.

    ``step(dt)`` propagates exactly with expm(A dt) (cached per dt) and returns the new formation;
    ``rate`` is f' = -A E; ``done`` once |E| <= ``tol`` [m] (the formation is then snapped to F_to).
    """

    def __init__(self, A, F_from, F_to, tol: float = 1e-3):
        self.A = validate_matrix(A)
        F_from = as_formation(F_from, "F_from")
        self.F_to = as_formation(F_to, "F_to", n=len(F_from))
        if self.A.shape[0] != len(F_from):
            raise ValueError(f"A is {self.A.shape[0]}x{self.A.shape[0]} but the formation has {len(F_from)} targets")
        if not (math.isfinite(tol) and tol > 0):
            raise ValueError(f"tol must be positive, got {tol!r}")
        self.tol = float(tol)
        self._set_error(formation_error(self.F_to, F_from))
        self.time = 0.0
        self._phi: dict[float, np.ndarray] = {}

    @property
    def formation(self) -> np.ndarray:
        return self.F_to - self.E

    @property
    def rate(self) -> np.ndarray:
        if self._rate is None:  # once per step (the leader's limits and the targets both read it)
            self._rate = np.zeros_like(self.E) if self.done else formation_rate(self.A, self.E)
        return self._rate

    @property
    def error_norm(self) -> float:
        """|E| [m] (Frobenius), kept up to date by :meth:`step`."""
        return self._norm

    def _set_error(self, E: np.ndarray) -> None:
        self.E = E
        flat = E.ravel()
        self._norm = math.sqrt(float(flat @ flat))
        self._rate = None

    @property
    def done(self) -> bool:
        return self.error_norm <= self.tol

    def step(self, dt: float) -> np.ndarray:
        if not self.done:
            phi = self._phi.get(dt)
            if phi is None:
                phi = self._phi[dt] = _transition(self.A.tobytes(), len(self.A), float(dt))
            self._set_error(phi @ self.E)
            self.time += dt
            if self.done:
                self._set_error(np.zeros_like(self.E))
        return self.formation
