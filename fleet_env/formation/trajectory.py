"""The leader's trajectory buffer, indexed by arc length (SPEC 2).

The leader moves along circular arcs (constant (v, gamma) over each step, eq. (1)). The buffer stores those
arcs: segment ``k`` starts at arc length ``s[k]`` at pose ``(x[k], y[k], theta[k])`` with curvature
``kappa[k]``, and ends where segment ``k + 1`` starts (the last one ends at the head, the leader's current
pose, at arc length ``s_head``). A pose at any arc length is therefore exact, not interpolated by a chord:
it is :func:`fleet_env.vehicle.arc_pose` from the segment's start, the same function the vehicles move by.

* Prefill: at reset the buffer holds one straight segment of length ``prefill`` behind the leader, so every
  target with ``h >= -prefill`` exists at t = 0. Queries behind the oldest stored point continue straight
  along the oldest heading.
* Bounded memory: segments lying wholly more than ``keep`` metres behind the head are dropped, and
  consecutive segments with the same curvature are merged, so the size stays bounded by the route's
  variety over ``keep`` metres rather than by the episode's length.
"""

from __future__ import annotations

import bisect
import math

import numpy as np

from fleet_env.vehicle import arc_pose


class TrajectoryBuffer:
    """Arc-length indexed record of the leader's path.

    Args:
        pose: the leader's start pose (x, y, theta).
        prefill: length [m] of the straight history laid behind the start.
        keep: how far [m] behind the head the record must stay exact (at least the rearmost target's |h|
            plus any reconfiguration); defaults to ``prefill``.
    """

    def __init__(self, pose, prefill: float = 30.0, keep: float | None = None, capacity: int = 256):
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"pose must be a finite (x, y, theta), got {pose!r}")
        if not (math.isfinite(prefill) and prefill > 0):
            raise ValueError(f"prefill must be positive, got {prefill!r}")
        keep = prefill if keep is None else keep
        if not (math.isfinite(keep) and keep > 0):
            raise ValueError(f"keep must be positive, got {keep!r}")
        self.keep = float(keep)
        self._data = np.zeros((max(int(capacity), 4), 5))  # columns: s, x, y, theta, kappa
        x0, y0, th0 = pose
        self._data[0] = (-prefill, x0 - prefill * math.cos(th0), y0 - prefill * math.sin(th0), th0, 0.0)
        self._n = 1
        self._starts = [-float(prefill)]  # column s of the stored segments, as a list (for bisect)
        self.s_head = 0.0
        self.head = pose.copy()

    # --------------------------------------------------------------- recording
    @property
    def segments(self) -> np.ndarray:
        """Stored segments (M, 5): columns s, x, y, theta, kappa (a view; do not modify)."""
        return self._data[: self._n]

    @property
    def s_tail(self) -> float:
        return float(self._data[0, 0])

    def extend(self, kappa: float, ds: float) -> np.ndarray:
        """Record the leader driving ``ds`` >= 0 metres at curvature ``kappa``; returns the new head pose."""
        if not (math.isfinite(kappa) and math.isfinite(ds)) or ds < 0:
            raise ValueError(f"extend needs finite kappa and ds >= 0, got kappa={kappa!r}, ds={ds!r}")
        if ds == 0.0:
            return self.head
        if self._data[self._n - 1, 4] != kappa:  # a new arc starts at the head
            if self._n == len(self._data):
                self._prune(force=True)
            self._data[self._n] = (self.s_head, *self.head, kappa)
            self._starts.append(self.s_head)
            self._n += 1
        # else: same curvature, the last segment simply grows (its end is the head)
        s0, x0, y0, th0, _ = self._data[self._n - 1].tolist()
        self.head = np.array(arc_pose(x0, y0, th0, float(kappa), self.s_head + ds - s0))
        self.s_head += ds
        if self._n > len(self._data) // 2 and self._starts[1] <= self.s_head - self.keep:
            self._prune()  # the oldest segment lies wholly behind the kept stretch
        return self.head

    def _prune(self, force: bool = False) -> None:
        limit = self.s_head - self.keep
        # segment k lies wholly behind `limit` when its successor starts before it
        drop = int(np.searchsorted(self._data[1 : self._n, 0], limit, side="right"))
        if drop:
            self._data[: self._n - drop] = self._data[drop : self._n]
            self._n -= drop
            del self._starts[:drop]
        if force and self._n == len(self._data):
            self._data = np.concatenate([self._data, np.zeros_like(self._data)])

    # --------------------------------------------------------------- queries
    def query(self, s) -> tuple[np.ndarray, np.ndarray]:
        """Poses (..., 3) and curvatures (...) at arc lengths ``s`` (array-like, each <= s_head)."""
        s = np.asarray(s, dtype=float)
        if s.size and max(s.ravel().tolist()) > self.s_head + 1e-9:
            raise ValueError(f"arc length {float(np.max(s))} lies ahead of the leader (s_head = {self.s_head})")
        seg = self._data[: self._n]
        k = np.searchsorted(seg[:, 0], s, side="right") - 1
        row = seg[np.maximum(k, 0)]
        kappa = np.where(k < 0, 0.0, row[..., 4])  # behind the oldest point: straight along its heading
        out = np.empty(s.shape + (3,))
        out[..., 0], out[..., 1], out[..., 2] = arc_pose(row[..., 1], row[..., 2], row[..., 3], kappa, s - row[..., 0])
        return out, kappa

    def pose_at_offset(self, h: float) -> tuple[float, float, float, float]:
        """:meth:`pose_at` for one offset ``h`` <= 0, on floats: ``(x, y, theta, kappa)``."""
        s = self.s_head + h
        if s > self.s_head + 1e-9:
            raise ValueError(f"arc length {s} lies ahead of the leader (s_head = {self.s_head})")
        k = bisect.bisect_right(self._starts, s) - 1
        s0, x0, y0, th0, kappa = self._data[max(k, 0)].tolist()
        if k < 0:
            kappa = 0.0  # behind the oldest point: straight along its heading
        return (*arc_pose(x0, y0, th0, kappa, s - s0), kappa)

    def pose_at(self, h) -> tuple[np.ndarray, np.ndarray]:
        """Poses and curvatures at ``s_head + h`` for curvilinear offsets ``h`` <= 0 (eq. (2))."""
        return self.query(self.s_head + np.asarray(h, dtype=float))
