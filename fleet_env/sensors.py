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
from typing import NamedTuple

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


def _first_hits(origins, rot, beams, normals, ends, own, circles, max_range, pq):
    """Nearest hit (S, K) [m] for S sensors at complex ``origins`` (S,) whose frames turn world vectors by
    ``rot`` = exp(-i theta) (S,), casting K beams along the sensor-frame unit vectors d: ``beams`` (2, K)
    rows d_x, d_y, ``normals`` (2, K) rows -d_y, d_x. Obstacles: M segments given by ``ends`` (2M,)
    complex, their start points then their end points; ``own`` (M, S) is NaN where segment m is sensor s's own body, else 0; the circles (C, 3)
    rows x, y, r. ``pq``: a (2M, S) complex work buffer. ``max_range`` where nothing is hit.

    In a sensor's frame the beams are the same K constant directions, so every (primitive, sensor, beam)
    term is a (primitive, sensor) vector dotted with d or its normal n: one matrix product. Ray t d meets
    the segment from p to r (its ends in that frame) where t = cross(p, r) / cross(d, r - p); it crosses
    the segment's line between the ends when p . n and r . n differ in sign (cross(p, d) = -p . n), and a
    hit needs t >= 0. Ray t d meets the circle of centre c and radius r at t = b - sqrt(b^2 - |c|^2 +
    r^2), b = c . d, for a sensor outside it (|c| >= r). Hits beyond ``max_range`` need no test: the final
    minimum with it drops them. The (primitive, sensor, beam) layout puts the reduction over primitives
    on the leading axis (several times cheaper than over the last).
    """
    S, K = len(origins), beams.shape[1]
    M = len(ends) // 2
    with np.errstate(divide="ignore", invalid="ignore"):
        np.multiply(ends[:, None] - origins, rot, out=pq)  # segment ends in each sensor's frame
        p, r = pq[:M], pq[M:]
        p_n, r_n = (pq.view(float).reshape(-1, 2) @ normals).reshape(2, M, S, K)
        t = ((p.conjugate() * r).imag + own)[:, :, None] / (r_n - p_n)  # NaN for the own body: no hit
        hit = (p_n * r_n <= 0.0) & (t >= 0.0)
        best = np.where(hit, t, np.inf).min(axis=0)
        if len(circles):
            m = ((circles[:, 0] + 1j * circles[:, 1])[:, None] - origins) * rot  # (C, S) centres, sensor frames
            b = (m.view(float).reshape(-1, 2) @ beams).reshape(len(circles), S, K)  # c . d
            out = (m * m.conjugate()).real - circles[:, 2:3] ** 2  # |c|^2 - r^2 >= 0: the sensor is outside
            disc = b * b - out[:, :, None]
            t = b - np.sqrt(np.maximum(disc, 0.0))
            hit = (disc >= 0.0) & (out[:, :, None] >= 0.0) & (t >= 0.0)
            np.minimum(best, np.where(hit, t, np.inf).min(axis=0), out=best)
    return np.minimum(best, float(max_range), out=best)


class _Layout(NamedTuple):
    """What :meth:`Lidar.scan_at` keeps per (vehicle model, scene, N, sensors)."""

    key: tuple
    refs: tuple  # the keyed objects, so their ids stay valid
    sensors: object  # the sensors argument it was built for (identity fast path)
    select: object  # slice (contiguous sensors) or index array
    local: np.ndarray  # (4,) complex footprint corners, vehicle frame
    local_next: np.ndarray  # (4,) the next corner of each (the edges' ends)
    ends: np.ndarray  # (2 (M + 4N),) complex segment starts, then ends: scene, then vehicles (filled per scan)
    starts_vehicles: np.ndarray  # (N, 4) view of the vehicles' segment starts in ``ends``
    ends_vehicles: np.ndarray  # (N, 4) view of the vehicles' segment ends
    own: np.ndarray  # (M + 4N, S) NaN where a segment is the sensor's own body, else 0
    pq: np.ndarray  # (2 (M + 4N), S) complex work buffer


class Lidar:
    """Range sensor model shared by every vehicle of a world."""

    def __init__(self, config: LidarConfig | None = None):
        self.config = config if config is not None else LidarConfig()
        self._bearings = self.config.bearings()
        c, s = np.cos(self._bearings), np.sin(self._bearings)
        self._beams = np.array([c, s])  # (2, K) beam directions d in the sensor frame
        self._normals = np.array([-s, c])  # (2, K) their left normals
        self._cache: _Layout | None = None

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
        lay = self._layout(params, geometry, len(z), sensors)
        # footprint edges of every vehicle after the scene's segments, in the preallocated buffers
        uc, zc = u[:, None], z[:, None]
        np.add(np.multiply(uc, lay.local, out=lay.starts_vehicles), zc, out=lay.starts_vehicles)
        np.add(np.multiply(uc, lay.local_next, out=lay.ends_vehicles), zc, out=lay.ends_vehicles)
        us = u[lay.select]
        origins = z[lay.select] + params.center_offset * us  # footprint centres of the sensing vehicles
        c = self.config
        ranges = _first_hits(origins, us.conjugate(), self._beams, self._normals, lay.ends, lay.own, geometry.circles, c.max_range, lay.pq)
        if c.noise_std > 0.0:
            if rng is None:
                raise ValueError("lidar.noise_std > 0 needs a numpy.random.Generator (rng)")
            ranges = np.clip(ranges + rng.normal(0.0, c.noise_std, ranges.shape), 0.0, c.max_range)
        return ranges

    def _layout(self, params: vm.VehicleParams, geometry: StaticGeometry, n: int, sensors) -> _Layout:
        """The cached :class:`_Layout` (rebuilt when the model, the scene, N or the sensors change)."""
        lay = self._cache
        if (
            lay is not None
            and sensors is lay.sensors
            and isinstance(sensors, (type(None), tuple, range))  # immutable: the same object, the same sensors
            and lay.refs[0] is params
            and lay.refs[1] is geometry
            and lay.key[2] == n
        ):
            return lay
        idx = np.arange(n) if sensors is None else np.asarray(sensors, dtype=int).reshape(-1)
        if len(idx) and (idx.min() < 0 or idx.max() >= n):
            raise ValueError(f"lidar sensors must be vehicle indices in [0, {n}), got {idx.tolist()}")
        key = (id(params), id(geometry), n, tuple(idx.tolist()))
        if lay is None or lay.key != key:
            local = params.footprint_local()
            local = local[:, 0] + 1j * local[:, 1]
            M = len(geometry.segments)
            segs = geometry.segments[:, :, 0] + 1j * geometry.segments[:, :, 1]  # (M, 2) complex
            total = M + 4 * n
            ends = np.empty(2 * total, dtype=complex)
            ends[:M], ends[total : total + M] = segs[:, 0], segs[:, 1]
            owner = np.concatenate([np.full(M, -1), np.repeat(np.arange(n), 4)])
            contiguous = len(idx) > 0 and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx)))
            lay = _Layout(
                key=key,
                refs=(params, geometry),
                sensors=sensors,
                select=slice(int(idx[0]), int(idx[0]) + len(idx)) if contiguous else idx,
                local=local,
                local_next=np.roll(local, -1),
                ends=ends,
                starts_vehicles=ends[M:total].reshape(n, 4),
                ends_vehicles=ends[total + M :].reshape(n, 4),
                own=np.where(owner[:, None] == idx[None, :], np.nan, 0.0),
                pq=np.empty((2 * total, len(idx)), dtype=complex),
            )
        self._cache = lay._replace(sensors=sensors)
        return self._cache
