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


def _cross(p, q):
    """2-D cross product p x q of vectors stored as complex numbers: Im(conj(p) q)."""
    return (p.conjugate() * q).imag


def _first_hits(origins, dirs, a, e, keep, circles, max_range):
    """Nearest hit (S, K) for S sensors at complex ``origins`` (S,) casting K beams along unit complex
    ``dirs`` (S, K), over the segments a -> a + e ((M,) complex each; pairs where ``keep`` (S, M) is False
    are ignored) and the circles (C, 3) rows x, y, r. ``max_range`` where nothing is hit.

    Ray o + t d meets segment a + u e where t = cross(w, e) / cross(d, e), u = cross(w, d) / cross(d, e),
    w = a - o; a hit needs 0 <= t <= max_range and 0 <= u <= 1.
    """
    best = np.full(dirs.shape, float(max_range))
    o, d = origins[:, None, None], dirs[:, :, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        if len(a):
            w = a - o  # (S, 1, M): the same for every beam of a sensor
            cwe = _cross(w, e)  # (S, 1, M)
            # the (S, K, M) terms in real arithmetic (complex products there cost ~3x, measured)
            dx, dy, ex, ey, wx, wy = d.real, d.imag, e.real, e.imag, w.real, w.imag
            den = dx * ey - dy * ex  # cross(d, e)
            t = cwe / den  # cross(w, e) / cross(d, e)
            u = (wx * dy - wy * dx) / den  # cross(w, d) / cross(d, e)
            # hits beyond max_range need no test: the minimum with max_range below drops them
            hit = (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
            if keep is not None:
                hit &= keep[:, None, :]
            best = np.minimum(best, np.where(hit, t, np.inf).min(axis=2))
        if len(circles):
            m = o - (circles[:, 0] + 1j * circles[:, 1])  # (S, 1, C)
            b = (m.conjugate() * d).real  # m . d
            c = (m * m.conjugate()).real - circles[:, 2] ** 2
            disc = b * b - c
            t = -b - np.sqrt(np.maximum(disc, 0.0))
            hit = (disc >= 0.0) & (c >= 0.0) & (t >= 0.0) & (t <= max_range)
            best = np.minimum(best, np.where(hit, t, np.inf).min(axis=2))
    return best


class Lidar:
    """Range sensor model shared by every vehicle of a world."""

    def __init__(self, config: LidarConfig | None = None):
        self.config = config if config is not None else LidarConfig()
        self._bearings = self.config.bearings()
        self._unit = np.exp(1j * self._bearings)  # beam directions in the sensor frame, as complex numbers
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
        local, edge, a, e, keep = self._buffers(params, geometry, n, idx)
        # footprint edges of every vehicle after the scene's segments, in the preallocated buffers
        M = len(geometry.segments)
        uc = u[:, None]
        a[M:] = (z[:, None] + uc * local).ravel()
        e[M:] = (uc * edge).ravel()
        us = u[idx]
        origins = z[idx] + params.center_offset * us  # footprint centres of the sensing vehicles
        ranges = _first_hits(origins, us[:, None] * self._unit, a, e, keep, geometry.circles, self.config.max_range)
        if self.config.noise_std > 0.0:
            if rng is None:
                raise ValueError("lidar.noise_std > 0 needs a numpy.random.Generator (rng)")
            ranges = np.clip(ranges + rng.normal(0.0, self.config.noise_std, ranges.shape), 0.0, self.config.max_range)
        return ranges

    def _buffers(self, params: vm.VehicleParams, geometry: StaticGeometry, n: int, idx: np.ndarray):
        """Cached per (params, scene, N, sensors): the footprint corners and edges in the vehicle frame, the
        segment buffers (static part filled) and which (sensor, segment) pairs count (not its own body)."""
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
                "value": (local[:, 0] + 1j * local[:, 1], edge[:, 0] + 1j * edge[:, 1], a, e, idx[:, None] != owner[None, :]),
            }
        return self._cache["value"]
