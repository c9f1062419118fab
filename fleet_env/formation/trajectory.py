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

    The segments are a list of ``(s, x, y, theta, kappa)`` tuples: the buffer grows by one arc per step and
    is read a few times per step, which plain floats do cheaper than numpy rows.
    """

    def __init__(self, pose, prefill: float = 30.0, keep: float | None = None):
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"pose must be a finite (x, y, theta), got {pose!r}")
        if not (math.isfinite(prefill) and prefill > 0):
            raise ValueError(f"prefill must be positive, got {prefill!r}")
        keep = prefill if keep is None else keep
        if not (math.isfinite(keep) and keep > 0):
            raise ValueError(f"keep must be positive, got {keep!r}")
        self.keep = float(keep)
        x0, y0, th0 = pose.tolist()
        prefill = float(prefill)
        self._rows = [(-prefill, x0 - prefill * math.cos(th0), y0 - prefill * math.sin(th0), th0, 0.0)]
        self._starts = [-prefill]  # column s of the rows (for bisect)
        self.s_head = 0.0
        self._head = (x0, y0, th0)

    # --------------------------------------------------------------- recording
    @property
    def segments(self) -> np.ndarray:
        """Stored segments (M, 5): columns s, x, y, theta, kappa (a copy)."""
        return np.array(self._rows, dtype=float).reshape(-1, 5)

    @property
    def head(self) -> np.ndarray:
        """The leader's pose at the head, (x, y, theta)."""
        return np.array(self._head)

    @property
    def s_tail(self) -> float:
        return self._starts[0]

    def extend(self, kappa: float, ds: float) -> None:
        """Record the leader driving ``ds`` >= 0 metres at curvature ``kappa`` (the new head pose is
        :attr:`head`)."""
        if not (math.isfinite(kappa) and math.isfinite(ds)) or ds < 0:
            raise ValueError(f"extend needs finite kappa and ds >= 0, got kappa={kappa!r}, ds={ds!r}")
        kappa, ds = float(kappa), float(ds)
        if ds != 0.0:
            rows, starts = self._rows, self._starts
            if rows[-1][4] != kappa:  # a new arc starts at the head
                rows.append((self.s_head, *self._head, kappa))
                starts.append(self.s_head)
            # else: same curvature, the last segment simply grows (its end is the head)
            s0, x0, y0, th0, _ = rows[-1]
            self.s_head += ds
            self._head = arc_pose(x0, y0, th0, kappa, self.s_head - s0)
            limit = self.s_head - self.keep
            if len(starts) > 1 and starts[1] <= limit:  # segments wholly behind the kept stretch go
                drop = bisect.bisect_right(starts, limit) - 1
                del rows[:drop], starts[:drop]

    # --------------------------------------------------------------- queries
    def query(self, s) -> tuple[np.ndarray, np.ndarray]:
        """Poses (..., 3) and curvatures (...) at arc lengths ``s`` (array-like, each <= s_head)."""
        s = np.asarray(s, dtype=float)
        if s.size and max(s.ravel().tolist()) > self.s_head + 1e-9:
            raise ValueError(f"arc length {float(np.max(s))} lies ahead of the leader (s_head = {self.s_head})")
        seg = self.segments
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
        s0, x0, y0, th0, kappa = self._rows[max(k, 0)]
        if k < 0:
            kappa = 0.0  # behind the oldest point: straight along its heading
        return (*arc_pose(x0, y0, th0, kappa, s - s0), kappa)

    def pose_at(self, h) -> tuple[np.ndarray, np.ndarray]:
        """Poses and curvatures at ``s_head + h`` for curvilinear offsets ``h`` <= 0 (eq. (2))."""
        return self.query(self.s_head + np.asarray(h, dtype=float))
