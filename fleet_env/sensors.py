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


def _first_hits(lay: "_Layout", origins, rot, beams, normals, circles, max_range):
    """Nearest hit (S, K) [m] for S sensors at complex ``origins`` (S,) whose frames turn world vectors by
    ``rot`` = exp(-i theta) (S,), casting K beams along the sensor-frame unit vectors d: ``beams`` (2, K)
    rows d_x, d_y, ``normals`` (2, K) rows -d_y, d_x. Obstacles: the T segments whose start and end points
    are ``lay.ends`` (2T,) complex (the sensors' own bodies excluded by ``lay.own``) and the circles (C, 3)
    rows x, y, r. ``max_range`` where nothing is hit. The work arrays are ``lay``'s.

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
    with np.errstate(divide="ignore", invalid="ignore"):
        np.multiply(lay.ends[:, None] - origins, rot, out=lay.pq)  # segment ends in each sensor's frame
        np.matmul(lay.pq_xy, normals, out=lay.dots)  # p . n and r . n for every beam
        np.multiply(np.conjugate(lay.p, out=lay.work), lay.r, out=lay.work)
        np.add(lay.work.imag, lay.own, out=lay.cross)  # cross(p, r); NaN for the own body: no hit
        t = lay.cross_ / (lay.r_n - lay.p_n)
        hit = (lay.p_n * lay.r_n <= 0.0) & (t >= 0.0)
        best = np.minimum.reduce(np.where(hit, t, np.inf), axis=0)
        if len(circles):
            m = ((circles[:, 0] + 1j * circles[:, 1])[:, None] - origins) * rot  # (C, S) centres, sensor frames
            b = (m.view(float).reshape(-1, 2) @ beams).reshape(len(circles), S, K)  # c . d
            out = (m * m.conjugate()).real - circles[:, 2:3] ** 2  # |c|^2 - r^2 >= 0: the sensor is outside
            disc = b * b - out[:, :, None]
            t = b - np.sqrt(np.maximum(disc, 0.0))
            hit = (disc >= 0.0) & (out[:, :, None] >= 0.0) & (t >= 0.0)
            np.minimum(best, np.minimum.reduce(np.where(hit, t, np.inf), axis=0), out=best)
    return np.minimum(best, float(max_range), out=best)


class _Layout(NamedTuple):
    """What :meth:`Lidar.scan_at` keeps per (vehicle model, scene, N, sensors): the segment buffers and the
    work arrays of :func:`_first_hits` (so one Lidar serves one env at a time; it is not thread-safe)."""

    key: tuple
    refs: tuple  # the keyed objects, so their ids stay valid
    sensors: object  # the sensors argument it was built for (identity fast path)
    select: object  # slice (contiguous sensors) or index array
    corners: np.ndarray  # (2, 1, 4) complex footprint corners, vehicle frame: each edge's start, then end
    ends: np.ndarray  # (2T,) complex: T = M + 4N segment starts (scene, then vehicles), then their ends
    vehicle_ends: np.ndarray  # (2, N, 4) view of the vehicles' starts and ends in ``ends`` (filled per scan)
    own: np.ndarray  # (T, S) NaN where a segment is the sensor's own body, else 0
    pq: np.ndarray  # (2T, S) complex: the ends in each sensor's frame
    p: np.ndarray  # (T, S) view: starts
    r: np.ndarray  # (T, S) view: ends
    pq_xy: np.ndarray  # (2T S, 2) float view of ``pq``
    dots: np.ndarray  # (2T S, K) float: ends . beam normals
    p_n: np.ndarray  # (T, S, K) view: p . n
    r_n: np.ndarray  # (T, S, K) view: r . n
    work: np.ndarray  # (T, S) complex scratch
    cross: np.ndarray  # (T, S) float: cross(p, r) (+ own)
    cross_: np.ndarray  # (T, S, 1) view of ``cross``


class Lidar:
    """Range sensor model shared by every vehicle of a world."""

    def __init__(self, config: LidarConfig | None = None):
        self.config = config if config is not None else LidarConfig()
        self._bearings = self.config.bearings()
        c, s = np.cos(self._bearings), np.sin(self._bearings)
        self._beams = np.array([c, s])  # (2, K) beam directions d in the sensor frame
        self._normals = np.array([-s, c])  # (2, K) their left normals
        self._cache: _Layout | None = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_cache"] = None  # its arrays are views of one another, which pickling would turn into copies
        return state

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
        # the vehicles' footprint edges (start and end corners) after the scene's segments, in place
        veh = lay.vehicle_ends
        np.add(np.multiply(u[:, None], lay.corners, out=veh), z[:, None], out=veh)
        us = u[lay.select]
        origins = z[lay.select] + params.center_offset * us  # footprint centres of the sensing vehicles
        c = self.config
        ranges = _first_hits(lay, origins, us.conjugate(), self._beams, self._normals, geometry.circles, c.max_range)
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
            T, S, K = M + 4 * n, len(idx), len(self._bearings)
            ends = np.empty(2 * T, dtype=complex)
            ends[:M], ends[T : T + M] = segs[:, 0], segs[:, 1]
            owner = np.concatenate([np.full(M, -1), np.repeat(np.arange(n), 4)])
            contiguous = S > 0 and np.array_equal(idx, np.arange(idx[0], idx[0] + S))
            pq = np.empty((2 * T, S), dtype=complex)
            dots = np.empty((2 * T * S, K))
            cross = np.empty((T, S))
            lay = _Layout(
                key=key,
                refs=(params, geometry),
                sensors=sensors,
                select=slice(int(idx[0]), int(idx[0]) + S) if contiguous else idx,
                corners=np.stack([local, np.roll(local, -1)])[:, None, :],
                ends=ends,
                vehicle_ends=ends.reshape(2, T)[:, M:].reshape(2, n, 4),
                own=np.where(owner[:, None] == idx[None, :], np.nan, 0.0),
                pq=pq,
                p=pq[:T],
                r=pq[T:],
                pq_xy=pq.view(float).reshape(-1, 2),
                dots=dots,
                p_n=dots[: T * S].reshape(T, S, K),
                r_n=dots[T * S :].reshape(T, S, K),
                work=np.empty((T, S), dtype=complex),
                cross=cross,
                cross_=cross[:, :, None],
            )
            assert np.shares_memory(lay.vehicle_ends, ends) and np.shares_memory(lay.p_n, dots)  # views, not copies
        self._cache = lay._replace(sensors=sensors)
        return self._cache
