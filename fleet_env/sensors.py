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
from fleet_env._validate import non_negative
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
        non_negative("lidar.noise_std", self.noise_std)

    def bearings(self) -> np.ndarray:
        """Beam directions (n_beams,) relative to the heading [rad]."""
        if self.n_beams == 1:
            return np.zeros(1)
        if self.fov >= 2.0 * math.pi - 1e-12:
            return -math.pi + 2.0 * math.pi * np.arange(self.n_beams) / self.n_beams
        return np.linspace(-self.fov / 2.0, self.fov / 2.0, self.n_beams)


def _ray_segments(ox, oy, dx, dy, a, e, max_range):
    """Distance along each ray (origins ox, oy; unit directions dx, dy; each (R, 1)) to each segment
    a -> a + e ((S, 2) each): (R, S), inf where missed. Needs ``np.errstate`` for parallel pairs."""
    wx, wy = a[:, 0] - ox, a[:, 1] - oy  # (R, S)
    ex, ey = e[:, 0], e[:, 1]
    denom = dx * ey - dy * ex  # cross(d, e)
    t = (wx * ey - wy * ex) / denom  # cross(w, e) / cross(d, e)
    u = (wx * dy - wy * dx) / denom  # cross(w, d) / cross(d, e)
    return np.where((t >= 0.0) & (t <= max_range) & (u >= 0.0) & (u <= 1.0), t, np.inf)


def _ray_circles(ox, oy, dx, dy, circles, max_range):
    """Distance along each ray to the first entry into each circle ((C, 3) rows x, y, r): (R, C)."""
    mx, my = ox - circles[:, 0], oy - circles[:, 1]
    b = mx * dx + my * dy
    c = mx * mx + my * my - circles[:, 2] ** 2
    disc = b * b - c
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    return np.where((disc >= 0.0) & (c >= 0.0) & (t >= 0.0) & (t <= max_range), t, np.inf)


def cast_rays(origins, directions, geometry: StaticGeometry, max_range: float, boxes=None, box_owner=None):
    """First-hit distance (R,) for rays ``origins`` (R, 2) along unit ``directions`` (R, 2).

    ``boxes`` (M, 4, 2) are extra convex quadrilaterals (the vehicles' footprints) and ``box_owner``
    (R,) gives, for each ray, the index of the box it must ignore (its own body), or -1.
    Rays that hit nothing return ``max_range``.
    """
    segs = geometry.segments
    a, e = segs[:, 0], segs[:, 1] - segs[:, 0]
    mask = None
    if boxes is not None and len(boxes):
        ba = boxes.reshape(-1, 2)
        be = np.roll(boxes, -1, axis=1).reshape(-1, 2) - ba
        a, e = np.concatenate([a, ba]), np.concatenate([e, be])
        if box_owner is not None:
            owner = np.concatenate([np.full(len(segs), -1), np.repeat(np.arange(len(boxes)), 4)])
            mask = np.asarray(box_owner)[:, None] == owner[None, :]
    return _first_hits(origins[:, 0:1], origins[:, 1:2], directions[:, 0:1], directions[:, 1:2], a, e, mask, geometry.circles, max_range)


def _first_hits(ox, oy, dx, dy, a, e, mask, circles, max_range):
    """Nearest hit over segments (a, e), minus the (R, S) ``mask``ed pairs, and circles: (R,)."""
    best = np.full(len(ox), float(max_range))
    with np.errstate(divide="ignore", invalid="ignore"):
        if len(a):
            d = _ray_segments(ox, oy, dx, dy, a, e, max_range)
            if mask is not None:
                d[mask] = np.inf
            best = np.minimum(best, d.min(axis=1))
        if len(circles):
            best = np.minimum(best, _ray_circles(ox, oy, dx, dy, circles, max_range).min(axis=1))
    return best


class Lidar:
    """Range sensor model shared by every vehicle of a world."""

    def __init__(self, config: LidarConfig | None = None):
        self.config = config if config is not None else LidarConfig()
        self._bearings = self.config.bearings()
        self._cache: dict = {}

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
        n = len(pose)
        idx = np.arange(n) if sensors is None else np.asarray(sensors, dtype=int)
        k = len(self._bearings)
        # footprint edges of every vehicle (start corners and edge vectors, rotated once), written after
        # the scene's segments in preallocated buffers
        c, s = np.cos(pose[:, 2:3]), np.sin(pose[:, 2:3])
        (lx, ly, lex, ley), a, e, mask = self._buffers(params, geometry, n, idx)
        S = len(geometry.segments)
        corners, edges = a[S:].reshape(n, 4, 2), e[S:].reshape(n, 4, 2)  # views of the buffers
        corners[..., 0] = pose[:, 0:1] + (c * lx - s * ly)
        corners[..., 1] = pose[:, 1:2] + (s * lx + c * ly)
        edges[..., 0] = c * lex - s * ley
        edges[..., 1] = s * lex + c * ley
        # rays from the footprint centres of the sensing vehicles
        off = params.center_offset
        ox = np.repeat(pose[idx, 0] + off * c[idx, 0], k)[:, None]
        oy = np.repeat(pose[idx, 1] + off * s[idx, 0], k)[:, None]
        ang = (pose[idx, 2:3] + self._bearings).reshape(-1, 1)
        ranges = _first_hits(ox, oy, np.cos(ang), np.sin(ang), a, e, mask, geometry.circles, self.config.max_range)
        ranges = ranges.reshape(len(idx), k)
        if self.config.noise_std > 0.0:
            if rng is None:
                raise ValueError("lidar.noise_std > 0 needs a numpy.random.Generator (rng)")
            ranges = np.clip(ranges + rng.normal(0.0, self.config.noise_std, ranges.shape), 0.0, self.config.max_range)
        return ranges

    def _buffers(self, params: vm.VehicleParams, geometry: StaticGeometry, n: int, idx: np.ndarray):
        """Cached per (params, scene, N, sensors): the footprint in the vehicle frame, the segment
        buffers (static part filled) and the own-body mask."""
        key = (id(params), id(geometry), n, idx.tobytes())
        if self._cache.get("key") != key:
            local = params.footprint_local()
            edge = np.roll(local, -1, axis=0) - local
            S = len(geometry.segments)
            a, e = np.empty((S + 4 * n, 2)), np.empty((S + 4 * n, 2))
            a[:S], e[:S] = geometry.segments[:, 0], geometry.segments[:, 1] - geometry.segments[:, 0]
            self._cache = {
                "key": key,
                "refs": (params, geometry),  # keep the ids above valid
                "value": ((local[:, 0], local[:, 1], edge[:, 0], edge[:, 1]), a, e, self._own_mask(S, n, idx)),
            }
        return self._cache["value"]

    def _own_mask(self, n_static: int, n: int, idx: np.ndarray) -> np.ndarray:
        """(R, S) True where a ray meets an edge of its own vehicle's footprint."""
        owner = np.concatenate([np.full(n_static, -1), np.repeat(np.arange(n), 4)])
        return np.repeat(idx, len(self._bearings))[:, None] == owner[None, :]
