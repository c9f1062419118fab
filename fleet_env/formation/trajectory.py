"""The leader's trajectory record, indexed by arc length (SPEC 2), for K copies at once.

The leader moves along circular arcs (constant (v, gamma) over each step, eq. (1)). The record stores those
arcs: segment ``k`` starts at arc length ``s[k]`` at pose ``(x[k], y[k], theta[k])`` with curvature
``kappa[k]``, and ends where segment ``k + 1`` starts (the last one ends at the head, the leader's current
pose, at arc length ``s_head``). A pose at any arc length is therefore exact, not interpolated by a chord:
it is :func:`fleet_env.vehicle.arc_pose` from the segment's start, the same function the vehicles move by.

* Prefill: at reset the record holds one straight segment of length ``prefill`` behind the leader, so every
  target with ``h >= -prefill`` exists at t = 0. Queries behind the oldest stored point continue straight
  along the oldest heading.
* Bounded memory: segments lying wholly more than ``keep`` metres behind the head are dropped, and
  consecutive segments with the same curvature are merged, so the size stays bounded by the route's
  variety over ``keep`` metres rather than by the episode's length.

:class:`Trajectories` holds K records in arrays (copies x segments); :meth:`Trajectories.query` answers
queries (k, Q) for many copies in one pass. :class:`TrajectoryBuffer` is one record (a view of one row).
"""

from __future__ import annotations

import math

import numpy as np

from fleet_env._jit import kernel
from fleet_env.vehicle import arc


class Trajectories:
    """K arc-length indexed records; rows ``lo[c] .. hi[c] - 1`` of the segment arrays are copy c's."""

    def __init__(self, n_copies: int, capacity: int = 64):
        K, L = int(n_copies), int(capacity)
        self.s0 = np.full((K, L), np.inf)  # segment starts; inf past the last row
        self.rows = np.zeros((K, L, 4))  # x, y, theta, kappa at each start
        self.lo = np.zeros(K, dtype=int)
        self.hi = np.zeros(K, dtype=int)
        self.s_head = np.zeros(K)
        self.head = np.zeros((K, 3))
        self.keep = np.ones(K)

    def reset(self, c: int, pose, prefill: float = 30.0, keep: float | None = None) -> None:
        """Copy ``c`` starts at ``pose`` with ``prefill`` metres of straight history behind it."""
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"pose must be a finite (x, y, theta), got {pose!r}")
        if not (math.isfinite(prefill) and prefill > 0):
            raise ValueError(f"prefill must be positive, got {prefill!r}")
        keep = prefill if keep is None else keep
        if not (math.isfinite(keep) and keep > 0):
            raise ValueError(f"keep must be positive, got {keep!r}")
        x0, y0, th0 = pose.tolist()
        prefill = float(prefill)
        self.s0[c] = np.inf
        self.s0[c, 0] = -prefill
        self.rows[c, 0] = (x0 - prefill * math.cos(th0), y0 - prefill * math.sin(th0), th0, 0.0)
        self.lo[c], self.hi[c] = 0, 1
        self.s_head[c], self.head[c], self.keep[c] = 0.0, (x0, y0, th0), float(keep)

    # --------------------------------------------------------------- recording
    def extend(self, kappa, ds) -> None:
        """Each copy's leader drove ``ds`` (K,) >= 0 metres at curvature ``kappa`` (K,) (every copy at once,
        in :func:`_extend`; a bad value raises before any copy changes)."""
        kappa, ds = np.ascontiguousarray(kappa, dtype=float).reshape(-1), np.ascontiguousarray(ds, dtype=float).reshape(-1)
        if len(kappa) != len(self.s0) or len(ds) != len(self.s0):
            raise ValueError(f"extend needs one kappa and one ds per copy ({len(self.s0)}), got {len(kappa)} and {len(ds)}")
        while True:
            code = _extend(self.s0, self.rows, self.lo, self.hi, self.s_head, self.head, self.keep, kappa, ds)
            if code == _EXTENDED:
                return
            if code <= _BAD:
                c = _BAD - code
                raise ValueError(f"extend needs finite kappa and ds >= 0, got kappa={kappa[c]!r}, ds={ds[c]!r} (copy {c})")
            self._make_room(code)  # copy `code` starts an arc with no row left: room first, then the whole step

    def _make_room(self, c: int) -> int:
        """Copy ``c``'s rows moved to the front (or every copy's arrays doubled); its new ``hi``."""
        lo, hi = int(self.lo[c]), int(self.hi[c])
        if lo == 0:  # full of live rows: double the capacity of every copy
            self.s0 = np.concatenate([self.s0, np.full_like(self.s0, np.inf)], axis=1)
            self.rows = np.concatenate([self.rows, np.zeros_like(self.rows)], axis=1)
            return hi
        n = hi - lo
        self.s0[c, :n], self.rows[c, :n] = self.s0[c, lo:hi].copy(), self.rows[c, lo:hi].copy()
        self.s0[c, n:] = np.inf
        self.lo[c], self.hi[c] = 0, n
        return n

    # --------------------------------------------------------------- queries
    def query(self, s, copies=None) -> tuple[np.ndarray, np.ndarray]:
        """Poses (k, Q, 3) and curvatures (k, Q) at arc lengths ``s`` (k, Q), each <= its copy's s_head,
        in the copies ``copies`` (index array; None: all)."""
        s = np.asarray(s, dtype=float)
        ids = np.arange(len(self.s0)) if copies is None else np.asarray(copies)
        s_head = self.s_head[ids]
        bad = ~(s <= s_head[:, None] + 1e-9)  # ahead of the head, or NaN
        if bad.any():
            c, q = np.argwhere(bad)[0]
            raise ValueError(f"arc length {float(s[c, q])} lies ahead of the leader or is not a number (copy {int(ids[c])}, s_head = {float(s_head[c])})")
        out, kappa = np.empty(s.shape + (3,)), np.empty(s.shape)
        _query(self.s0, self.rows, self.lo, self.hi, ids.astype(np.int64), np.ascontiguousarray(s), out, kappa)
        return out, kappa

    def segments(self, c: int) -> np.ndarray:
        """Copy ``c``'s stored segments (M, 5): columns s, x, y, theta, kappa (a copy)."""
        lo, hi = int(self.lo[c]), int(self.hi[c])
        return np.concatenate([self.s0[c, lo:hi, None], self.rows[c, lo:hi]], axis=1)


class TrajectoryBuffer:
    """One arc-length indexed record of the leader's path (row ``copy`` of ``store``; its own by default).

    Args:
        pose: the leader's start pose (x, y, theta).
        prefill: length [m] of the straight history laid behind the start.
        keep: how far [m] behind the head the record must stay exact (at least the rearmost target's |h|
            plus any reconfiguration); defaults to ``prefill``.
    """

    def __init__(self, pose, prefill: float = 30.0, keep: float | None = None, store: Trajectories | None = None, copy: int = 0):
        self.store = store if store is not None else Trajectories(1)
        self.copy = copy
        self.store.reset(copy, pose, prefill, keep)

    @property
    def segments(self) -> np.ndarray:
        """Stored segments (M, 5): columns s, x, y, theta, kappa (a copy)."""
        return self.store.segments(self.copy)

    @property
    def head(self) -> np.ndarray:
        """The leader's pose at the head, (x, y, theta)."""
        return self.store.head[self.copy].copy()

    @property
    def s_head(self) -> float:
        return float(self.store.s_head[self.copy])

    @property
    def s_tail(self) -> float:
        return float(self.store.s0[self.copy, self.store.lo[self.copy]])

    @property
    def keep(self) -> float:
        return float(self.store.keep[self.copy])

    def extend(self, kappa: float, ds: float) -> None:
        """Record the leader driving ``ds`` >= 0 metres at curvature ``kappa`` (the new head pose is
        :attr:`head`); the store's other records stay as they are (:meth:`Trajectories.extend` moves all)."""
        K = len(self.store.s0)
        kappas, lengths = np.zeros(K), np.zeros(K)
        kappas[self.copy], lengths[self.copy] = kappa, ds
        self.store.extend(kappas, lengths)

    @classmethod
    def view(cls, store: Trajectories, copy: int) -> "TrajectoryBuffer":
        """Row ``copy`` of ``store`` as it is (nothing reset)."""
        buf = cls.__new__(cls)
        buf.store, buf.copy = store, copy
        return buf

    def query(self, s) -> tuple[np.ndarray, np.ndarray]:
        """Poses (..., 3) and curvatures (...) at arc lengths ``s`` (array-like, each <= s_head)."""
        s = np.asarray(s, dtype=float)
        pose, kappa = self.store.query(s.reshape(1, -1), np.array([self.copy]))
        return pose.reshape(s.shape + (3,)), kappa.reshape(s.shape)

    def pose_at(self, h) -> tuple[np.ndarray, np.ndarray]:
        """Poses and curvatures at ``s_head + h`` for curvilinear offsets ``h`` <= 0 (eq. (2))."""
        return self.query(self.s_head + np.asarray(h, dtype=float))


@kernel
def _query(s0, rows, lo, hi, ids, s, out, kappa):
    """:meth:`Trajectories.query` into ``out`` (k, Q, 3) and ``kappa`` (k, Q): for the arc length
    ``s[j, q]`` of copy ``ids[j]``, the last of its segments (rows ``lo .. hi - 1``, starts ``s0``
    ascending) starting at or before it, and the pose :func:`fleet_env.vehicle.arc` along that segment's
    arc; behind the oldest kept segment, straight on (curvature 0) from its start."""
    for j in range(s.shape[0]):
        c = ids[j]
        first, n = lo[c], hi[c]
        for q in range(s.shape[1]):
            a, b = 0, n  # the number of starts <= s (a binary search: numpy's searchsorted side="right")
            while a < b:
                m = (a + b) // 2
                if s0[c, m] <= s[j, q]:
                    a = m + 1
                else:
                    b = m
            row = a - 1
            behind = row < first
            if behind:
                row = first
            k = 0.0 if behind else rows[c, row, 3]
            x, y, th = arc(rows[c, row, 0], rows[c, row, 1], rows[c, row, 2], k, s[j, q] - s0[c, row])
            out[j, q, 0], out[j, q, 1], out[j, q, 2] = x, y, th
            kappa[j, q] = k


_EXTENDED, _BAD = -1, -2  # _extend's codes (besides a copy that needs room)


@kernel
def _extend(s0, rows, lo, hi, s_head, head, keep, kappa, ds):
    """:meth:`Trajectories.extend` in place (eq. (1) along each step's arc: :func:`fleet_env.vehicle.arc`); returns ``_EXTENDED``, or before changing anything
    ``_BAD - c`` for the first copy c with a non-finite kappa or ds or a ds < 0, or the first copy c that
    starts a new arc with every row of its arrays in use. Per copy that moved (ds > 0): a new segment at
    the head where the curvature changes (the same curvature: the last segment grows), the head carried
    along the last segment's arc (:func:`fleet_env.vehicle.arc`), and ``lo`` past the segments wholly more
    than ``keep`` behind the head."""
    K, L = s0.shape
    for c in range(K):
        if not (math.isfinite(kappa[c]) and math.isfinite(ds[c]) and ds[c] >= 0.0):
            return _BAD - c
    for c in range(K):
        if ds[c] > 0.0 and rows[c, hi[c] - 1, 3] != kappa[c] and hi[c] == L:
            return c
    for c in range(K):
        if not ds[c] > 0.0:
            continue
        if rows[c, hi[c] - 1, 3] != kappa[c]:  # a new arc starts at the head
            at = hi[c]
            s0[c, at] = s_head[c]
            rows[c, at, 0], rows[c, at, 1], rows[c, at, 2], rows[c, at, 3] = head[c, 0], head[c, 1], head[c, 2], kappa[c]
            hi[c] = at + 1
        last = hi[c] - 1
        s_head[c] += ds[c]
        x, y, th = arc(rows[c, last, 0], rows[c, last, 1], rows[c, last, 2], kappa[c], s_head[c] - s0[c, last])
        head[c, 0], head[c, 1], head[c, 2] = x, y, th
        limit = s_head[c] - keep[c]
        while hi[c] - lo[c] > 1 and s0[c, min(lo[c] + 1, L - 1)] <= limit:
            lo[c] += 1
    return _EXTENDED
