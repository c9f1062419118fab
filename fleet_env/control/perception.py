"""The lidar expert's obstacles: a short memory of scan points, clustered and fitted with ellipses (SPEC 6's
lidar substitute; a choice where the paper, whose obstacles are known, is silent).

A 16-beam scan hits a 1-2 m box with one or two beams at a time, a different face point each step. One
scan alone gives a dot where the box is (the fit's thinnest ellipse) and a new dot, at another place, the
next step. :class:`ScanMemory` keeps each follower's points for ``MEMORY_S`` seconds, carried into its
current frame by dead reckoning, and fits ellipses to the clusters of all of them:

* the points of the observed neighbours (the vehicles of the observation, leader included) are dropped on
  arrival and, where a neighbour is now, from the memory (a vehicle is not an obstacle, and it moves);
* a hit is a surface: what lies behind it is unseen, so each point stands for a disc of radius
  ``PRIOR_RADIUS`` just behind it (away from the sensor), and a cluster's ellipse contains its discs;
* what lies between the beams is unseen too: a hit stands for a surface reaching half-way to the
  neighbouring beams (at most ``WEDGE_MAX`` across its beam; :func:`unseen_wedges`), remembered like the
  hit until a later beam passes through it short of its own hit (``SEEN_WIDTH``). Without it a box 6 m
  ahead between two beams is a dot on one side that grows, and moves across the path, as the follower
  comes closer, and the limit cycle, which draws a far vehicle towards the cycle, first steers it into
  the box's unseen part.
"""

from __future__ import annotations

import math

import numpy as np

from fleet_env import vehicle as vm
from fleet_env.control.ellipses import fit_ellipse, scan_points

MEMORY_S = 2.0  # [s] how long a hit point is remembered
PRIOR_RADIUS = 0.1  # [m] the disc behind each hit point that a fitted obstacle contains
GAP = 1.0  # [m] points closer than this belong to one obstacle
WEDGE_MAX = 1.5  # [m] the farthest across its beam that a hit stands for an unseen surface
SEEN_WIDTH = 0.15  # [m] a beam that passes this close to a point, short of its own hit, has seen the point free
VEHICLE_CLEARANCE = 0.3  # [m] a point within a vehicle's enclosing radius plus this of an observed vehicle is on it
_DISC = np.exp(1j * np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False))


def moved_frame(points: np.ndarray, v: float, gamma: float, dt: float, params: vm.VehicleParams) -> np.ndarray:
    """Points (M, 2) of the vehicle's frame of the last step, in its frame now, after it drove (v, gamma)
    for ``dt`` [s] (dead reckoning with the shared kinematics, :func:`fleet_env.vehicle.arc_pose`)."""
    x, y, th = vm.arc_pose(0.0, 0.0, 0.0, vm.curvature(gamma, params.wheelbase), v * dt)
    c, s = math.cos(float(th)), math.sin(float(th))
    dx, dy = points[:, 0] - float(x), points[:, 1] - float(y)
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy])


class ScanMemory:
    """Each key's (a follower's) remembered points, in its rear-axle frame: their ages [s] and whether each
    is a hit (a surface seen) or stands for what a hit's beam spacing leaves unseen (:func:`unseen_wedges`)."""

    def __init__(self, bearings, max_range: float, dt: float, params: vm.VehicleParams):
        self.bearings, self.max_range, self.dt, self.params = np.asarray(bearings, dtype=float), float(max_range), float(dt), params
        self.points: dict = {}

    def forget(self, key) -> None:
        self.points[key] = (np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=bool))

    def update(self, key, ranges, neighbours, v: float, gamma: float) -> np.ndarray:
        """This step's scan ``ranges`` (B,) and observed neighbours' centres (K, 2) (both relative to the
        footprint centre) after driving (v, gamma) for a step: the obstacles' ellipses (M, 5) in the
        rear-axle frame (the remembered points, then this scan's, less those where a neighbour is now)."""
        ranges = np.asarray(ranges, dtype=float)
        nb = np.asarray(neighbours, dtype=float).reshape(-1, 2)
        old = self._remembered(key, ranges, v, gamma)
        new = self._arrivals(ranges, nb)
        pts, age, solid = (np.concatenate([a, b]) for a, b in zip(old, new))
        far = ~_near(pts, nb + [self.params.center_offset, 0.0], self._on_vehicle())  # where an observed vehicle is now (they move)
        pts, age, solid = pts[far], age[far], solid[far]
        self.points[key] = (pts, age, solid)
        return np.asarray([self._fit(pts[idx]) for idx in _clusters(pts)], dtype=float).reshape(-1, 5)

    def _on_vehicle(self) -> float:
        """A point within this of an observed vehicle's centre is on it [m]."""
        return self.params.enclosing_radius + VEHICLE_CLEARANCE

    def _arrivals(self, ranges: np.ndarray, nb: np.ndarray):
        """This scan's points (rear-axle frame), ages (0) and solidity: the hits off the observed vehicles
        ``nb`` (sensor frame) and their unseen wedges (:func:`unseen_wedges`)."""
        hits, beams = scan_points(ranges, self.bearings, self.max_range)
        mine = ~_near(hits, nb, self._on_vehicle())  # a hit on an observed vehicle is no obstacle, nor its wedge
        hits, beams = hits[mine], beams[mine]
        wedge = unseen_wedges(ranges[beams], self.bearings, beams)
        new = np.concatenate([hits, wedge]) + [self.params.center_offset, 0.0]
        return new, np.zeros(len(new)), np.concatenate([np.ones(len(hits), dtype=bool), np.zeros(len(wedge), dtype=bool)])

    def _remembered(self, key, ranges: np.ndarray, v: float, gamma: float):
        """``key``'s points, ages and solidity carried into this step's frame by dead reckoning, aged by a
        step: less those older than MEMORY_S and the unseen ones a beam of ``ranges`` now sees through."""
        old, age, was = self.points.get(key, (np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=bool)))
        if len(old):
            old = moved_frame(old, v, gamma, self.dt, self.params)
            seen = _seen_through(old - [self.params.center_offset, 0.0], ranges, self.bearings)
            keep = (age + self.dt <= MEMORY_S + 1e-9) & (was | ~seen)
            old, age, was = old[keep], age[keep] + self.dt, was[keep]
        return old, age, was

    def _fit(self, pts: np.ndarray):
        """The ellipse containing each point's disc of PRIOR_RADIUS behind it (away from the sensor)."""
        z = pts[:, 0] - self.params.center_offset + 1j * pts[:, 1]
        away = z / np.maximum(np.abs(z), 1e-9)
        centres = pts[:, 0] + 1j * pts[:, 1] + PRIOR_RADIUS * away
        ring = (centres[:, None] + PRIOR_RADIUS * _DISC[None, :]).ravel()
        return fit_ellipse(np.column_stack([np.concatenate([pts[:, 0], ring.real]), np.concatenate([pts[:, 1], ring.imag])]))


def unseen_wedges(ranges: np.ndarray, bearings: np.ndarray, beams: np.ndarray) -> np.ndarray:
    """Points (4 per hit, (K * 4, 2), sensor frame) standing for what this step's hits ``ranges`` (K,) of the
    beams ``beams`` (of the scan's ``bearings``, any order) leave unseen: the surface a beam hits may
    reach half-way to the nearer of its two neighbouring beams, on both sides (at most ``WEDGE_MAX``
    across the beam), at the hit's range. A box between two beams is otherwise a dot that grows, and
    moves, as the vehicle comes closer. A scan of one beam has no neighbours: no points."""
    wrapped = np.mod(np.asarray(bearings, dtype=float), 2.0 * math.pi)
    b = np.sort(wrapped)
    if len(beams) == 0 or len(b) < 2:
        return np.zeros((0, 2))
    gaps = np.diff(np.concatenate([b, [b[0] + 2.0 * math.pi]]))  # beam j to j + 1, the last to the first (a partial view's widest)
    half = 0.5 * np.minimum(gaps, np.roll(gaps, 1))[np.searchsorted(b, wrapped[beams])]
    half = np.minimum(half, np.arcsin(np.minimum(WEDGE_MAX / np.maximum(ranges, 1e-9), 1.0)))
    ang = np.asarray(bearings)[beams][:, None] + half[:, None] * np.array([-1.0, -0.5, 0.5, 1.0])[None, :]
    r = np.repeat(ranges[:, None], 4, axis=1)
    return np.column_stack([(r * np.cos(ang)).ravel(), (r * np.sin(ang)).ravel()])


def _near(points: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """Which points (M, 2) lie within ``radius`` of any of ``centres`` (K, 2)."""
    if len(points) == 0 or len(centres) == 0:
        return np.zeros(len(points), dtype=bool)
    return np.min(np.hypot(points[:, None, 0] - centres[None, :, 0], points[:, None, 1] - centres[None, :, 1]), axis=1) <= radius


def _seen_through(points: np.ndarray, ranges: np.ndarray, bearings: np.ndarray) -> np.ndarray:
    """Which points (M, 2) (sensor frame) a beam of this scan passes within ``SEEN_WIDTH`` of, short of its
    hit (or of its range, unhit): free space now."""
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    u = np.stack([np.cos(bearings), np.sin(bearings)], axis=-1)  # (B, 2)
    along = points @ u.T  # (M, B)
    across = np.abs(points[:, 0:1] * u[None, :, 1] - points[:, 1:2] * u[None, :, 0])
    return ((along > 0.0) & (across <= SEEN_WIDTH) & (along < ranges[None, :] - SEEN_WIDTH)).any(axis=1)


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
