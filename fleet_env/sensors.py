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


def _first_hits(origins, rot, beams, a, e, own, circles, max_range):
    """Nearest hit (S, K) [m] for S sensors at complex ``origins`` (S,) whose frames turn world vectors by
    ``rot`` = exp(-i theta) (S,), casting K beams along the sensor-frame unit vectors ``beams`` (K, 2), over
    the segments a -> a + e ((M,) complex each; ``own`` (M, S) is NaN where segment m is sensor s's own
    body, else 0) and the circles (C, 3) rows x, y, r. ``max_range`` where nothing is hit.

    In a sensor's frame the beams are the same K constant directions d, so every (primitive, sensor, beam)
    term is a primitive-by-sensor number times d: one matrix product each. Ray t d meets segment p + u q
    (p, q: the segment's start and edge in that frame) where t = cross(p, q) / cross(d, q),
    u = cross(p, d) / cross(d, q); a hit needs t >= 0 and 0 <= u <= 1. Ray t d meets the circle of centre
    c and radius r at t = b - sqrt(b^2 - |c|^2 + r^2), b = c . d, for a sensor outside it (|c| >= r).
    Hits beyond ``max_range`` need no test: the final minimum with it drops them. The (M, S, K) layout
    puts the reduction over primitives on the leading axis (several times cheaper than the last).
    """
    S = len(origins)
    best = np.full((S, len(beams)), float(max_range))
    with np.errstate(divide="ignore", invalid="ignore"):
        if len(a):
            p = (a[:, None] - origins) * rot  # (M, S) segment starts in each sensor's frame
            q = e[:, None] * rot  # (M, S) segment edges
            # cross(d, q) = d . (q_y, -q_x) and cross(p, d) = d . (-p_y, p_x): the real and imaginary parts of
            # -i q and i p, dotted with d in one product
            rows = np.concatenate([-1j * q, 1j * p]).view(float).reshape(-1, 2) @ beams.T
            den, num = rows.reshape(2, len(a), S, -1)
            t = ((p.conjugate() * q).imag + own)[:, :, None] / den  # cross(p, q) / cross(d, q); NaN: own body
            u = num / den
            hit = (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
            np.minimum(best, np.where(hit, t, np.inf).min(axis=0), out=best)
        if len(circles):
            c = (circles[:, 0] + 1j * circles[:, 1])[:, None]
            m = (c - origins) * rot  # (C, S) centres in each sensor's frame
            b = (m.view(float).reshape(-1, 2) @ beams.T).reshape(len(circles), S, -1)  # c . d
            out = (m * m.conjugate()).real - circles[:, 2:3] ** 2  # |c|^2 - r^2 >= 0: the sensor is outside
            disc = b * b - out[:, :, None]
            t = b - np.sqrt(np.maximum(disc, 0.0))
            hit = (disc >= 0.0) & (out[:, :, None] >= 0.0) & (t >= 0.0)
            np.minimum(best, np.where(hit, t, np.inf).min(axis=0), out=best)
    return best


class Lidar:
    """Range sensor model shared by every vehicle of a world."""

    def __init__(self, config: LidarConfig | None = None):
        self.config = config if config is not None else LidarConfig()
        self._bearings = self.config.bearings()
        self._unit = np.stack([np.cos(self._bearings), np.sin(self._bearings)], axis=1)  # (K, 2) sensor frame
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
        return self.scan_at(pose[:, 0] + 1j * pose[:, 1], np.exp(1j * pose[:, 2]), params, geometry, rng, sensors)

    def scan_at(self, z, u, params: vm.VehicleParams, geometry: StaticGeometry, rng: np.random.Generator | None = None, sensors=None):
        """:meth:`scan` for vehicles given as complex numbers: rear-axle positions ``z`` = x + iy (N,) and
        headings ``u`` = exp(i theta) (N,) (the env computes them once per step for all its geometry)."""
        n = len(z)
        idx = np.arange(n) if sensors is None else np.asarray(sensors, dtype=int)
        local, edge, a, e, own = self._buffers(params, geometry, n, idx)
        # footprint edges of every vehicle after the scene's segments, in the preallocated buffers
        M = len(geometry.segments)
        uc = u[:, None]
        a[M:] = (z[:, None] + uc * local).ravel()
        e[M:] = (uc * edge).ravel()
        us = u[idx]
        origins = z[idx] + params.center_offset * us  # footprint centres of the sensing vehicles
        ranges = _first_hits(origins, us.conjugate(), self._unit, a, e, own, geometry.circles, self.config.max_range)
        if self.config.noise_std > 0.0:
            if rng is None:
                raise ValueError("lidar.noise_std > 0 needs a numpy.random.Generator (rng)")
            ranges = np.clip(ranges + rng.normal(0.0, self.config.noise_std, ranges.shape), 0.0, self.config.max_range)
        return ranges

    def _buffers(self, params: vm.VehicleParams, geometry: StaticGeometry, n: int, idx: np.ndarray):
        """Cached per (params, scene, N, sensors): the footprint corners and edges in the vehicle frame, the
        segment buffers (static part filled) and the (segment, sensor) pairs that do not count (its own
        body: NaN)."""
        key = (id(params), id(geometry), n, idx.tobytes())
        if self._cache.get("key") != key:
            local = params.footprint_local()
            edge = np.roll(local, -1, axis=0) - local
            M = len(geometry.segments)
            segs = geometry.segments[:, :, 0] + 1j * geometry.segments[:, :, 1]  # (M, 2) complex
            a, e = np.empty(M + 4 * n, dtype=complex), np.empty(M + 4 * n, dtype=complex)
            a[:M], e[:M] = segs[:, 0], segs[:, 1] - segs[:, 0]
            owner = np.concatenate([np.full(M, -1), np.repeat(np.arange(n), 4)])
            self._cache = {
                "key": key,
                "refs": (params, geometry),  # keep the ids above valid
                "value": (local[:, 0] + 1j * local[:, 1], edge[:, 0] + 1j * edge[:, 1], a, e, np.where(owner[:, None] == idx[None, :], np.nan, 0.0)),
            }
        return self._cache["value"]
