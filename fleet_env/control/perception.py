"""The lidar expert's obstacles: a short memory of scan points, clustered and fitted with ellipses (SPEC 6's
lidar substitute; a choice where the paper, whose obstacles are known, is silent).

A 16-beam scan hits a 1-2 m box with one or two beams at a time, a different face point each step. One
scan alone gives a dot where the box is (the fit's thinnest ellipse) and a new dot, at another place, the
next step. :class:`ScanMemory` keeps each follower's hit points for ``MEMORY_S`` seconds, carried into its
current frame by dead reckoning, and fits ellipses to the clusters of all of them:

* the points of the observed neighbours (the vehicles of the observation, leader included) are dropped on
  arrival and, where a neighbour is now, from the memory (a vehicle is not an obstacle, and it moves);
* a hit is a surface: what lies behind it is unseen, so each point stands for a disc of radius
  ``PRIOR_RADIUS`` just behind it (away from the sensor), and a cluster's ellipse contains its discs.
"""

from __future__ import annotations

import math

import numpy as np

from fleet_env import vehicle as vm
from fleet_env.control.ellipses import fit_ellipse, scan_points

MEMORY_S = 2.0  # [s] how long a hit point is remembered
PRIOR_RADIUS = 0.1  # [m] the disc behind each hit point that a fitted obstacle contains
GAP = 1.0  # [m] points closer than this belong to one obstacle
_DISC = np.exp(1j * np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False))


def moved_frame(points: np.ndarray, v: float, gamma: float, dt: float, params: vm.VehicleParams) -> np.ndarray:
    """Points (M, 2) of the vehicle's frame of the last step, in its frame now, after it drove (v, gamma)
    for ``dt`` [s] (dead reckoning with the shared kinematics, :func:`fleet_env.vehicle.arc_pose`)."""
    x, y, th = vm.arc_pose(0.0, 0.0, 0.0, vm.curvature(gamma, params.wheelbase), v * dt)
    c, s = math.cos(float(th)), math.sin(float(th))
    dx, dy = points[:, 0] - float(x), points[:, 1] - float(y)
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy])


class ScanMemory:
    """Each key's (a follower's) remembered hit points, in its rear-axle frame, and their ages [s]."""

    def __init__(self, bearings, max_range: float, dt: float, params: vm.VehicleParams):
        self.bearings, self.max_range, self.dt, self.params = np.asarray(bearings, dtype=float), float(max_range), float(dt), params
        self.points: dict = {}

    def forget(self, key) -> None:
        self.points[key] = (np.zeros((0, 2)), np.zeros(0))

    def update(self, key, ranges, neighbours, v: float, gamma: float) -> np.ndarray:
        """This step's scan ``ranges`` (B,) and observed neighbours' centres (K, 2) (both relative to the
        footprint centre) after driving (v, gamma) for a step: the obstacles' ellipses (M, 5) in the
        rear-axle frame."""
        off = self.params.center_offset
        pts, beams = scan_points(ranges, self.bearings, self.max_range)
        pts = pts + [off, 0.0]
        nb = np.asarray(neighbours, dtype=float).reshape(-1, 2) + [off, 0.0]
        old, age = self.points.get(key, (np.zeros((0, 2)), np.zeros(0)))
        if len(old):  # the remembered points in this step's frame
            old = moved_frame(old, v, gamma, self.dt, self.params)
            keep = age + self.dt <= MEMORY_S + 1e-9
            old, age = old[keep], age[keep] + self.dt
        pts, age = np.concatenate([old, pts]), np.concatenate([age, np.zeros(len(pts))])
        if len(nb) and len(pts):
            near = np.min(np.hypot(pts[:, None, 0] - nb[None, :, 0], pts[:, None, 1] - nb[None, :, 1]), axis=1) <= self.params.enclosing_radius + 0.3
            pts, age = pts[~near], age[~near]
        self.points[key] = (pts, age)
        return np.asarray([self._fit(pts[idx]) for idx in _clusters(pts)], dtype=float).reshape(-1, 5)

    def _fit(self, pts: np.ndarray):
        """The ellipse containing each point's disc of PRIOR_RADIUS behind it (away from the sensor)."""
        z = pts[:, 0] - self.params.center_offset + 1j * pts[:, 1]
        away = z / np.maximum(np.abs(z), 1e-9)
        centres = pts[:, 0] + 1j * pts[:, 1] + PRIOR_RADIUS * away
        ring = (centres[:, None] + PRIOR_RADIUS * _DISC[None, :]).ravel()
        return fit_ellipse(np.column_stack([np.concatenate([pts[:, 0], ring.real]), np.concatenate([pts[:, 1], ring.imag])]))


def _clusters(pts: np.ndarray) -> list[np.ndarray]:
    """Index arrays of the groups of points linked by chains of points closer than GAP (single linkage)."""
    n = len(pts)
    if n == 0:
        return []
    close = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1]) < GAP
    label = np.full(n, -1)
    for start in range(n):
        if label[start] >= 0:
            continue
        label[start] = start
        frontier = [start]
        while frontier:
            nxt = np.flatnonzero(close[frontier].any(axis=0) & (label < 0))
            label[nxt] = start
            frontier = nxt.tolist()
    return [np.flatnonzero(label == k) for k in np.unique(label)]
