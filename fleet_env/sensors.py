"""2-D lidar: vectorised ray casting over all vehicles and beams (numpy, no pymunk call per ray).

Each vehicle carries a range sensor at its footprint centre. Beam ``k`` of ``n_beams`` points at
``theta + bearing_k`` with bearings spread evenly over the field of view (a full circle does not repeat its
first beam). A beam returns the distance [m] to the first surface it meets: obstacles, road boundaries and
other vehicles' footprints, never the vehicle's own body; ``max_range`` when nothing is in range. Optional
Gaussian noise (std ``noise_std`` [m]) is drawn from the caller's ``numpy.random.Generator`` and the result is
clipped to [0, max_range].

The geometry is exact: ray / segment, ray / circle and ray / capsule (road boundaries have a radius)
intersections, agreeing with pymunk's ``segment_query_first`` to rounding (see the tests).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fleet_env import vehicle as vm
from fleet_env.world import StaticGeometry

_EPS = 1e-12


@dataclass(frozen=True)
class LidarConfig:
    """Lidar parameters.

    Attributes:
        n_beams: number of beams.
        fov: field of view [rad], centred on the heading; 2 pi for a full scan.
        max_range: range [m] reported when a beam hits nothing.
        noise_std: standard deviation of additive Gaussian range noise [m] (0 = ideal sensor).
    """

    n_beams: int = 32
    fov: float = 2.0 * math.pi
    max_range: float = 10.0
    noise_std: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.n_beams, (int, np.integer)) or self.n_beams < 1:
            raise ValueError(f"lidar.n_beams must be a positive integer, got {self.n_beams!r}")
        if not (math.isfinite(self.fov) and 0.0 < self.fov <= 2.0 * math.pi):
            raise ValueError(f"lidar.fov must lie in (0, 2 pi], got {self.fov!r}")
        if not (math.isfinite(self.max_range) and self.max_range > 0.0):
            raise ValueError(f"lidar.max_range must be positive, got {self.max_range!r}")
        if not (math.isfinite(self.noise_std) and self.noise_std >= 0.0):
            raise ValueError(f"lidar.noise_std must be >= 0, got {self.noise_std!r}")

    def bearings(self) -> np.ndarray:
        """Beam directions (n_beams,) relative to the heading [rad]."""
        if self.n_beams == 1:
            return np.zeros(1)
        if self.fov >= 2.0 * math.pi - 1e-12:
            return -math.pi + 2.0 * math.pi * np.arange(self.n_beams) / self.n_beams
        return np.linspace(-self.fov / 2.0, self.fov / 2.0, self.n_beams)


def _ray_segments(origin, direction, a, b, max_range):
    """Distance along each ray (R,) to each segment a-b (S,): (R, S), inf where missed."""
    e = b - a  # (S, 2)
    w = a[None, :, :] - origin[:, None, :]  # (R, S, 2)
    dx, dy = direction[:, None, 0], direction[:, None, 1]
    denom = dx * e[None, :, 1] - dy * e[None, :, 0]  # cross(d, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / denom  # cross(w, e) / cross(d, e)
        u = (w[..., 0] * dy - w[..., 1] * dx) / denom  # cross(w, d) / cross(d, e)
    hit = (np.abs(denom) > _EPS) & (t >= 0.0) & (t <= max_range) & (u >= 0.0) & (u <= 1.0)
    return np.where(hit, t, np.inf)


def _ray_circles(origin, direction, centre, radius, max_range):
    """Distance along each ray (R,) to the first entry into each circle (C,): (R, C), inf where missed."""
    m = origin[:, None, :] - centre[None, :, :]  # (R, C, 2)
    b = np.einsum("rcd,rd->rc", m, direction)
    c = np.einsum("rcd,rcd->rc", m, m) - radius[None, :] ** 2
    disc = b * b - c
    with np.errstate(invalid="ignore"):
        t = -b - np.sqrt(disc)
    hit = (disc >= 0.0) & (c >= 0.0) & (t >= 0.0) & (t <= max_range)
    return np.where(hit, t, np.inf)


def _ray_capsules(origin, direction, a, b, radius, max_range):
    """Distance to capsules (segment a-b swept by a disc of ``radius``): (R, K), inf where missed."""
    e = b - a
    n = np.stack([-e[:, 1], e[:, 0]], axis=1) / np.linalg.norm(e, axis=1, keepdims=True) * radius[:, None]
    sides = np.concatenate(
        [_ray_segments(origin, direction, a + n, b + n, max_range), _ray_segments(origin, direction, a - n, b - n, max_range)],
        axis=1,
    )
    caps = np.concatenate(
        [_ray_circles(origin, direction, a, radius, max_range), _ray_circles(origin, direction, b, radius, max_range)],
        axis=1,
    )
    k = len(a)
    return np.minimum(np.minimum(sides[:, :k], sides[:, k:]), np.minimum(caps[:, :k], caps[:, k:]))


def cast_rays(origins, directions, geometry: StaticGeometry, max_range: float, boxes=None, box_owner=None):
    """First-hit distance (R,) for rays ``origins`` (R, 2) along unit ``directions`` (R, 2).

    ``boxes`` (M, 4, 2) are extra convex quadrilaterals (the vehicles' footprints) and ``box_owner``
    (R,) gives, for each ray, the index of the box it must ignore (its own body), or -1.
    Rays that hit nothing return ``max_range``.
    """
    r = len(origins)
    best = np.full(r, float(max_range))
    if len(geometry.edges):
        best = np.minimum(best, _ray_segments(origins, directions, geometry.edges[:, 0], geometry.edges[:, 1], max_range).min(axis=1))
    if len(geometry.circles):
        best = np.minimum(best, _ray_circles(origins, directions, geometry.circles[:, :2], geometry.circles[:, 2], max_range).min(axis=1))
    if len(geometry.capsules):
        best = np.minimum(
            best,
            _ray_capsules(origins, directions, geometry.capsules[:, 0], geometry.capsules[:, 1], geometry.capsule_radius, max_range).min(axis=1),
        )
    if boxes is not None and len(boxes):
        m = len(boxes)
        a = boxes.reshape(-1, 2)
        b = np.roll(boxes, -1, axis=1).reshape(-1, 2)
        d = _ray_segments(origins, directions, a, b, max_range).reshape(r, m, 4).min(axis=2)  # (R, M)
        if box_owner is not None:
            own = np.asarray(box_owner)
            mask = own[:, None] == np.arange(m)[None, :]
            d = np.where(mask, np.inf, d)
        best = np.minimum(best, d.min(axis=1))
    return best


class Lidar:
    """Range sensor model shared by every vehicle of a world."""

    def __init__(self, config: LidarConfig | None = None):
        self.config = config if config is not None else LidarConfig()
        self._bearings = self.config.bearings()

    @property
    def bearings(self) -> np.ndarray:
        return self._bearings

    def rays(self, pose, params: vm.VehicleParams) -> tuple[np.ndarray, np.ndarray]:
        """World-frame origins (N, 2) and unit beam directions (N, n_beams, 2) for (N, 3) poses."""
        pose = np.asarray(pose, dtype=float)
        return vm.footprint_centres(pose, params), self._directions(pose[:, 2])

    def _directions(self, theta) -> np.ndarray:
        ang = theta[:, None] + self._bearings[None, :]
        return np.stack([np.cos(ang), np.sin(ang)], axis=-1)

    def scan(self, pose, params: vm.VehicleParams, geometry: StaticGeometry, rng: np.random.Generator | None = None, sensors=None):
        """Ranges (S, n_beams) [m] from the vehicles ``sensors`` (indices; default all) at (N, 3) ``pose``.

        Every vehicle's footprint is an obstacle to the others' beams. Noise needs ``rng`` when enabled.
        """
        pose = np.asarray(pose, dtype=float)
        idx = np.arange(len(pose)) if sensors is None else np.asarray(sensors, dtype=int)
        k = len(self._bearings)
        origins, dirs = self.rays(pose[idx], params)
        ranges = cast_rays(
            np.repeat(origins, k, axis=0),
            dirs.reshape(-1, 2),
            geometry,
            self.config.max_range,
            boxes=vm.footprints(pose, params),
            box_owner=np.repeat(idx, k),
        ).reshape(len(idx), k)
        if self.config.noise_std > 0.0:
            if rng is None:
                raise ValueError("lidar.noise_std > 0 needs a numpy.random.Generator (rng)")
            ranges = np.clip(ranges + rng.normal(0.0, self.config.noise_std, ranges.shape), 0.0, self.config.max_range)
        return ranges
