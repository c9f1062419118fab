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


def time_to_reach(A, E0, threshold: float, dt: float = 0.1, t_max: float = 3600.0) -> float:
    """First time t (a multiple of ``dt``) at which the exact solution of eq. (7) has |E(t)| <= ``threshold``
    [m] (inf if not within ``t_max``). |E| decreases strictly (eq. (10)), so this is the reconfiguration's
    duration on its own clock; far shorter than the bound ln(|E0| / threshold) / min_i |a_i|."""
    A, E0 = np.asarray(A, dtype=float), np.asarray(E0, dtype=float)
    return _time_to_reach(A.tobytes(), len(A), E0.tobytes(), float(threshold), float(dt), float(t_max))


@functools.lru_cache(maxsize=512)
def _time_to_reach(a_bytes: bytes, n: int, e_bytes: bytes, threshold: float, dt: float, t_max: float) -> float:
    phi = _transition(a_bytes, n, dt)
    E = np.frombuffer(e_bytes, dtype=float).reshape(n, -1)
    for k in range(int(t_max / dt) + 1):
        if float(np.sum(E * E)) <= threshold * threshold:
            return k * dt
        E = phi @ E
    return math.inf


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


_TAYLOR_TERMS = 24  # expm(A sigma dt) as a power series in sigma: exact to ~1e-16 while sigma |A dt| <= 2
_POWERS = np.arange(_TAYLOR_TERMS).reshape(1, -1)


@functools.lru_cache(maxsize=512)
def _series(a_bytes: bytes, n: int, dt: float) -> tuple[np.ndarray, float]:
    """(A dt)^k / k! for k < _TAYLOR_TERMS, rows (K, n * n), so that expm(A sigma dt) = sum_k sigma^k (A dt)^k / k!
    without a matrix exponential per step, and |A dt|_1 (the series serves while sigma |A dt|_1 <= 2)."""
    M = np.frombuffer(a_bytes, dtype=float).reshape(n, n) * dt
    terms = [np.eye(n)]
    for k in range(1, _TAYLOR_TERMS):
        terms.append(terms[-1] @ M / k)
    out = np.stack(terms).reshape(_TAYLOR_TERMS, n * n)
    out.setflags(write=False)
    return out, float(np.abs(M).sum(axis=0).max())


class Reconfiguration:
    """A running SFR: moves the formation from its current value to ``F_to`` with E' = A E.

    ``step(dt)`` propagates exactly and returns the new formation; ``done`` once |E| <= ``tol`` [m] (the formation is then snapped to F_to).

    Time scale: ``speed`` = sigma >= 0 (set by the caller before each step) runs eq. (7) on a slowed
    clock, E' = sigma A E, propagated exactly with expm(A sigma dt) (a cached power series in sigma). The formation then moves along
    exactly the same path in formation coordinates (the certificate of :func:`fleet_env.formation.certify`
    holds unchanged), only more slowly. The leader uses it to start a reconfiguration smoothly (sigma
    ramps up from 0, so the targets' velocities do not step) and to keep every target moving forward.
    ``rate`` is then f' = -sigma A E and ``acceleration`` f'' = -sigma^2 A^2 E - sigma' A E.
    """

    def __init__(self, A, F_from, F_to, tol: float = 1e-3, speed: float = 1.0):
        self.A = validate_matrix(A)
        F_from = as_formation(F_from, "F_from")
        self.F_to = as_formation(F_to, "F_to", n=len(F_from))
        if self.A.shape[0] != len(F_from):
            raise ValueError(f"A is {self.A.shape[0]}x{self.A.shape[0]} but the formation has {len(F_from)} targets")
        if not (math.isfinite(tol) and tol > 0):
            raise ValueError(f"tol must be positive, got {tol!r}")
        self.tol = float(tol)
        self.speed, self.speed_rate = max(float(speed), 0.0), 0.0
        self._set_error(formation_error(self.F_to, F_from))
        self.time = 0.0  # on the SFR's own clock (sum of sigma dt)
        self.elapsed = 0.0  # wall-clock time since the start [s]

    @property
    def formation(self) -> np.ndarray:
        return self.F_to - self.E

    @property
    def unscaled_rate(self) -> np.ndarray:
        """f' = -A E at sigma = 1 (eq. (19)-(20)) (:func:`unscaled_rates` of this one)."""
        if self._rate is None:  # once per step (the leader's limits and the targets both read it)
            unscaled_rates([self])
        return self._rate

    @property
    def rate(self) -> np.ndarray:
        """f' = -sigma A E [m/s], rows (h_i', l_i') (:func:`motion_all` of this one)."""
        return motion_all([self])[1][0]

    @property
    def acceleration(self) -> np.ndarray:
        """f'' = -sigma^2 A^2 E - sigma' A E [m/s^2] (the derivative of :attr:`rate`; :func:`motion_all`)."""
        return motion_all([self])[2][0]

    def set_speed(self, sigma: float, rate: float = 0.0) -> None:
        """Set sigma >= 0 for the next step and its rate of change sigma' [1/s]."""
        self.speed, self.speed_rate = max(float(sigma), 0.0), float(rate)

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
        """Advance by ``dt`` [s] on the scaled clock (:func:`step_all` with this one); the new formation."""
        step_all([self], dt)
        return self.formation


def unscaled_rates(sfrs) -> np.ndarray:
    """f' = -A E at sigma = 1 (eq. (19)-(20)) of each Reconfiguration of ``sfrs`` (all of one size), (k, N, 2):
    one batched product (zeros for those done); each object keeps its row as its ``unscaled_rate``."""
    U = np.matmul(-np.stack([r.A for r in sfrs]), np.stack([r.E for r in sfrs]))  # (-A) E, as formation_rate
    for r, u in zip(sfrs, U):
        if r.done:
            u[:] = 0.0
        r._rate = u
    return U


def motion_all(sfrs) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The formations F_to - E, rates f' = -sigma A E, accelerations f'' = -sigma^2 A^2 E - sigma' A E
    (zeros for those done) and goals F_to of the Reconfigurations ``sfrs`` (all of one size), each
    (k, N, 2), at their current speeds sigma and sigma'."""
    U = np.stack([r.unscaled_rate for r in sfrs])
    speed = np.array([r.speed for r in sfrs])[:, None, None]
    square = np.array([r.speed**2 for r in sfrs])[:, None, None]
    speed_rate = np.array([r.speed_rate for r in sfrs])[:, None, None]
    AE = -U  # A E
    accel = -square * np.matmul(np.stack([r.A for r in sfrs]), AE) - speed_rate * AE
    done = np.array([r.done for r in sfrs])
    if done.any():
        accel[done] = 0.0
    F_to = np.stack([r.F_to for r in sfrs])
    return F_to - np.stack([r.E for r in sfrs]), speed * U, accel, F_to


def step_all(sfrs, dt: float) -> None:
    """Advance each Reconfiguration of ``sfrs`` by ``dt`` [s]: E <- expm(A sigma dt) E (eq. (7) on the
    scaled clock), then snapped to 0 once |E| <= tol. The transition matrices are the cached power series
    in sigma (scipy beyond its reach, the cached expm(A dt) at sigma = 1); those of all the running ones
    of one size are summed in one batched product and applied in another (the same products, bit for
    bit, as one at a time)."""
    dt = float(dt)
    groups: dict[int, list] = {}
    for r in sfrs:
        r.elapsed += dt
        if not r.done and r.speed > 0.0:
            groups.setdefault(len(r.A), []).append(r)
    for n, run in groups.items():
        phis, summed = [None] * len(run), []
        for j, r in enumerate(run):
            key = r.A.tobytes()
            series, norm = _series(key, n, dt)
            if r.speed * norm > 2.0:  # beyond the series' reach: scipy (not cached per sigma)
                phis[j] = expm(r.A * (dt * r.speed))
            elif r.speed == 1.0:
                phis[j] = _transition(key, n, dt)
            else:
                summed.append((j, series))
        if summed:
            speeds = np.array([run[j].speed for j, _ in summed])[:, None, None]
            phi = np.matmul(speeds**_POWERS, np.stack([series for _, series in summed])).reshape(-1, n, n)  # (m, 1, K) x (m, K, n * n)
            for (j, _), p in zip(summed, phi):
                phis[j] = p
        E = np.matmul(np.stack(phis), np.stack([r.E for r in run]))
        for r, e in zip(run, E):
            r._set_error(e)
            r.time += dt * r.speed
            if r.done:
                r._set_error(np.zeros_like(r.E))
