"""Sensors: a small interface (:class:`Sensor`) and the 2-D lidar, ray casting over copies x vehicles x beams
in one compiled kernel (no pymunk call per ray).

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
from typing import Protocol, Sequence

import numpy as np

from fleet_env import vehicle as vm
from fleet_env._jit import kernel
from fleet_env._validate import check_declared, declared, documented
from fleet_env.world import StaticGeometry


@documented
@dataclass(frozen=True)
class LidarConfig:
    """Lidar parameters.

    Attributes:
        n_beams: number of beams.
        fov: field of view [rad], centred on the heading; 2 pi for a full scan.
        max_range: range [m] reported when a beam hits nothing.
        noise_std: standard deviation of additive Gaussian range noise [m] (0 = ideal sensor).
    """

    n_beams: int = declared(32, int, 1, 1024)
    fov: float = declared(2.0 * math.pi, float, 0.0, 2.0 * math.pi, open_low=True, unit="rad")
    max_range: float = declared(10.0, float, 1e-3, 1e3, unit="m")
    noise_std: float = declared(0.0, float, 0.0, 100.0, unit="m")

    def __post_init__(self) -> None:
        check_declared(self, "lidar")

    def bearings(self) -> np.ndarray:
        """Beam directions (n_beams,) relative to the heading [rad]."""
        if self.n_beams == 1:
            return np.zeros(1)
        if self.fov >= 2.0 * math.pi - 1e-12:
            return -math.pi + 2.0 * math.pi * np.arange(self.n_beams) / self.n_beams
        return np.linspace(-self.fov / 2.0, self.fov / 2.0, self.n_beams)


class Sensor(Protocol):
    """What the engine asks of a sensor carried by the followers (one observation term each).

    ``bind(n_copies, params, n_vehicles, sensors)`` once, ``set_scene(copy, geometry)`` whenever a copy is
    reset, then ``measure(z, u, copies, rngs)`` every step: readings (k, S, size) for the k copies
    ``copies`` (index array) from the vehicles ``sensors``, with vehicles given as complex rear-axle
    positions ``z`` (k, V) and headings ``u`` = exp(i theta) (k, V); ``rngs`` the copies' generators (noise).
    """

    name: str
    size: int

    def bind(self, n_copies: int, params: vm.VehicleParams, n_vehicles: int, sensors: Sequence[int]) -> None: ...

    def set_scene(self, copy: int, geometry: StaticGeometry) -> None: ...

    def measure(self, z: np.ndarray, u: np.ndarray, copies: np.ndarray, rngs: Sequence[np.random.Generator]) -> np.ndarray: ...


@kernel
def _segment_hits(best, o, p, r, dirs, max_range):
    """Ray o + t d (``dirs`` (B,) complex unit d) against the segment from ``p`` to ``r`` (complex): the
    nearest t >= 0 into ``best`` (B,). With p, r relative to o, the ray crosses the segment's line between
    its ends where cross(d, p) and cross(d, r) differ in sign, at t = cross(p, r) / cross(d, r - p). A
    segment farther than ``max_range`` from o is skipped (it cannot be hit inside the range); a beam along
    the segment's line (denominator 0) never hits it."""
    p, r = p - o, r - o
    e = r - p
    ee = e.real * e.real + e.imag * e.imag
    w = 0.0 if ee == 0.0 else min(max(-(p.real * e.real + p.imag * e.imag) / ee, 0.0), 1.0)
    cx, cy = p.real + w * e.real, p.imag + w * e.imag  # the segment's closest point to o
    if cx * cx + cy * cy > max_range * max_range:
        return
    pr = p.real * r.imag - p.imag * r.real  # cross(p, r)
    for b in range(len(dirs)):
        dx, dy = dirs[b].real, dirs[b].imag
        pn, rn = dx * p.imag - dy * p.real, dx * r.imag - dy * r.real  # cross(d, p), cross(d, r)
        den = rn - pn
        if pn * rn <= 0.0 and den != 0.0:
            t = pr / den
            if 0.0 <= t < best[b]:
                best[b] = t


@kernel
def _circle_hits(best, o, c, radius, dirs, max_range):
    """Ray o + t d against the circle of centre ``c`` and radius ``radius``, for a sensor outside it
    (|c - o| >= radius; inside, never a hit): t = b - sqrt(b^2 - |m|^2 + radius^2), m = c - o, b = m . d."""
    mx, my = c.real - o.real, c.imag - o.imag
    out = mx * mx + my * my - radius * radius
    if out < 0.0 or math.sqrt(mx * mx + my * my) - radius > max_range:
        return
    for k in range(len(dirs)):
        b = mx * dirs[k].real + my * dirs[k].imag
        disc = b * b - out
        if disc >= 0.0:
            t = b - math.sqrt(disc)
            if 0.0 <= t < best[k]:
                best[k] = t


@kernel
def _cast(out, copies, z, u, sensors, seg_a, seg_b, seg_n, circles, circle_n, edges, middle, center_offset, beams, max_range):
    """Noise-free ranges ``out`` (k, S, B) [m]: for each row j of the copies ``copies`` (k,) (their
    vehicles at complex rear axles ``z`` (k, V), headings ``u`` = exp(i theta) (k, V)), each sensing
    vehicle ``sensors`` (S,) casts the B beams ``beams`` (sensor-frame unit vectors, complex) from its
    footprint centre against its copy's scene segments ``seg_a`` -> ``seg_b`` (K, M) (the first
    ``seg_n[copy]``), circles (K, C, 3) rows x, y, r (the first ``circle_n[copy]``) and, for every other
    vehicle, the two edges of its footprint that can face the sensor (``edges`` (2, 2, 2, 2): start or
    end, the sensor ahead of the footprint's ``middle``?, on its left?, front/rear or side edge; local
    complex corners): a beam from outside a convex footprint enters it through one of these."""
    S, B, V = len(sensors), len(beams), z.shape[1]
    dirs = np.empty(B, dtype=np.complex128)
    best = np.empty(B)
    for j in range(len(copies)):
        c = copies[j]
        for si in range(S):
            v = sensors[si]
            us = u[j, v]
            o = z[j, v] + center_offset * us
            for b in range(B):
                dirs[b] = us * beams[b]
                best[b] = max_range
            for m in range(seg_n[c]):
                _segment_hits(best, o, seg_a[c, m], seg_b[c, m], dirs, max_range)
            for m in range(circle_n[c]):
                _circle_hits(best, o, circles[c, m, 0] + 1j * circles[c, m, 1], circles[c, m, 2], dirs, max_range)
            for m in range(V):
                if m == v:
                    continue
                zm, um = z[j, m], u[j, m]
                q = (o - zm) * um.conjugate()  # the sensor in that vehicle's frame
                f, left = 1 if q.real > middle else 0, 1 if q.imag > 0.0 else 0
                for which in range(2):
                    _segment_hits(best, o, um * edges[0, f, left, which] + zm, um * edges[1, f, left, which] + zm, dirs, max_range)
            for b in range(B):
                out[j, si, b] = best[b]


class Lidar:
    """Range sensor model shared by every vehicle of a world, for one copy (:meth:`scan`) or many
    (:meth:`bind`, :meth:`set_scene`, :meth:`measure`: the :class:`Sensor` interface)."""

    name = "lidar"

    def __init__(self, config: LidarConfig | None = None):
        self.config = config if config is not None else LidarConfig()
        self._bearings = self.config.bearings()
        c, s = np.cos(self._bearings), np.sin(self._bearings)
        self._dirs = c + 1j * s  # (B,) beam directions d in the sensor frame
        self.size = len(self._bearings)
        self._bound = None

    @property
    def bearings(self) -> np.ndarray:
        return self._bearings

    def rays(self, pose, params: vm.VehicleParams) -> tuple[np.ndarray, np.ndarray]:
        """World-frame origins (N, 2) and unit beam directions (N, n_beams, 2) for (N, 3) poses."""
        pose = np.asarray(pose, dtype=float)
        ang = pose[:, 2:3] + self._bearings[None, :]
        return vm.footprint_centres(pose, params), np.stack([np.cos(ang), np.sin(ang)], axis=-1)

    # ------------------------------------------------------------------ many copies
    def bind(self, n_copies: int, params: vm.VehicleParams, n_vehicles: int, sensors: Sequence[int]) -> None:
        """Prepare for ``n_copies`` worlds of ``n_vehicles`` vehicles each, the vehicles ``sensors`` sensing."""
        idx = np.asarray(list(sensors), dtype=int).reshape(-1)
        if len(idx) and (idx.min() < 0 or idx.max() >= n_vehicles):
            raise ValueError(f"lidar sensors must be vehicle indices in [0, {n_vehicles}), got {idx.tolist()}")
        self._bound = _Bound(n_copies, params, n_vehicles, idx)

    def set_scene(self, copy: int, geometry: StaticGeometry) -> None:
        """Copy ``copy``'s static geometry (after a reset)."""
        self._bound.set_scene(copy, geometry)

    def measure(self, z, u, copies, rngs) -> np.ndarray:
        """Ranges (k, S, n_beams) [m] in the copies ``copies`` (see :class:`Sensor`), cast by the kernel
        ``_cast``. Every vehicle's footprint is an obstacle to the others' beams; noise draws from each
        copy's generator in turn."""
        bd = self._bound
        k, V = z.shape
        if V != bd.n_vehicles:
            raise ValueError(f"the lidar was bound to {bd.n_vehicles} vehicles, got {V}")
        ids = np.arange(bd.n_copies) if copies is None else np.asarray(copies).reshape(-1)
        c = self.config
        if c.noise_std > 0.0 and (rngs is None or any(rngs[copy] is None for copy in ids.tolist())):
            raise ValueError("lidar.noise_std > 0 needs a numpy.random.Generator (rng)")
        out = np.empty((k, len(bd.sensors), self.size))
        _cast(out, ids.astype(np.int64), np.ascontiguousarray(z, dtype=complex), np.ascontiguousarray(u, dtype=complex), bd.sensors,
              bd.seg_start, bd.seg_end, bd.seg_count, bd.circles, bd.circle_count, bd.edges, bd.middle, float(bd.params.center_offset),
              self._dirs, float(c.max_range))
        if c.noise_std > 0.0:
            for j, copy in enumerate(ids.tolist()):
                out[j] = np.clip(out[j] + rngs[copy].normal(0.0, c.noise_std, out[j].shape), 0.0, c.max_range)
        return out

    # ------------------------------------------------------------------ one world
    def scan(self, pose, params: vm.VehicleParams, geometry: StaticGeometry, rng: np.random.Generator | None = None, sensors=None):
        """Ranges (S, n_beams) [m] from the vehicles ``sensors`` (indices; default all) at (N, 3) ``pose``
        in one world: :meth:`measure` with one copy. Noise needs ``rng`` when enabled."""
        pose = np.asarray(pose, dtype=float)
        n = len(pose)
        one = Lidar(self.config)
        one.bind(1, params, n, range(n) if sensors is None else sensors)
        one.set_scene(0, geometry)
        z, u = (pose[:, 0] + 1j * pose[:, 1])[None], np.exp(1j * pose[:, 2])[None]
        return one.measure(z, u, None, [rng])[0]


class _Bound:
    """A lidar's per-copy scene arrays, padded to the most segments and circles of any copy (each copy's
    counts say how many are its own), and the vehicles' footprint."""

    def __init__(self, n_copies: int, params, n_vehicles: int, sensors: np.ndarray):
        self.n_copies, self.params, self.n_vehicles = n_copies, params, n_vehicles
        self.sensors = np.asarray(sensors, dtype=np.int64)
        local = params.footprint_local()  # corners rear-right, front-right, front-left, rear-left
        c = local[:, 0] + 1j * local[:, 1]
        self.middle = float(0.5 * (local[0, 0] + local[1, 0]))  # the footprint's centre along the vehicle
        # the facing edges, by the sensor's side of the vehicle: the front edge 1 -> 2 or the rear one 3 -> 0,
        # the left edge 2 -> 3 or the right one 0 -> 1; edges[start or end, ahead of the middle?, on the
        # left?] = (that corner of the front/rear edge, that corner of the side edge)
        front = {True: (1, 2), False: (3, 0)}
        side = {True: (2, 3), False: (0, 1)}
        self.edges = np.array([[[[c[front[f][e]], c[side[lft][e]]] for lft in (False, True)] for f in (False, True)] for e in (0, 1)])
        self.seg_start = np.zeros((n_copies, 0), dtype=complex)
        self.seg_end = np.zeros((n_copies, 0), dtype=complex)
        self.seg_count = np.zeros(n_copies, dtype=np.int64)
        self.circles = np.zeros((n_copies, 0, 3))
        self.circle_count = np.zeros(n_copies, dtype=np.int64)

    def set_scene(self, copy: int, geometry: StaticGeometry) -> None:
        segs = geometry.segments[:, :, 0] + 1j * geometry.segments[:, :, 1]  # (M, 2) complex
        M, C = len(segs), len(geometry.circles)
        if M > self.seg_start.shape[1]:  # grow every copy's padding
            grow = M - self.seg_start.shape[1]
            self.seg_start = np.pad(self.seg_start, ((0, 0), (0, grow)))
            self.seg_end = np.pad(self.seg_end, ((0, 0), (0, grow)))
        if C > self.circles.shape[1]:
            self.circles = np.pad(self.circles, ((0, 0), (0, C - self.circles.shape[1]), (0, 0)))
        self.seg_start[copy, :M], self.seg_end[copy, :M], self.seg_count[copy] = segs[:, 0], segs[:, 1], M
        self.circles[copy, :C], self.circle_count[copy] = geometry.circles, C
