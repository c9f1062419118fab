"""Sensors: a small interface (:class:`Sensor`) and the 2-D lidar, ray casting over copies x vehicles x beams
in numpy passes of up to 64 copies (no pymunk call per ray).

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


def _first_hits(ends, own, origins, rot, beams, normals, circles, max_range):
    """Nearest hit (k, S, B) [m] in k copies for S sensors at complex ``origins`` (k, S) whose frames turn
    world vectors by ``rot`` = exp(-i theta) (k, S), casting B beams along the sensor-frame unit vectors d:
    ``beams`` (2, B) rows d_x, d_y, ``normals`` (2, B) rows -d_y, d_x. Obstacles: T segments per copy and
    sensor with starts ``ends[:, :T]`` and ends ``ends[:, T:]`` (k, 2T, S) complex, ``own`` (k, T, S) NaN
    where a segment must not be seen (padding), else 0; circles (k, C, 3) rows x, y, r (NaN rows:
    padding). ``max_range`` where nothing is hit.

    In a sensor's frame the beams are the same B constant directions, so every (primitive, sensor, beam)
    term is a (primitive, sensor) vector dotted with d or its normal n: one matrix product. Ray t d meets
    the segment from p to r (its ends in that frame) where t = cross(p, r) / cross(d, r - p); it crosses
    the segment's line between the ends when p . n and r . n differ in sign (cross(p, d) = -p . n), and a
    hit needs t >= 0. Ray t d meets the circle of centre c and radius r at t = b - sqrt(b^2 - |c|^2 +
    r^2), b = c . d, for a sensor outside it (|c| >= r). Hits beyond ``max_range`` need no test: the final
    minimum with it drops them. The (copy, primitive, sensor, beam) layout reduces over primitives on an
    outer axis (several times cheaper than over the last). A beam along a segment's line divides by zero
    (inf or NaN, never a hit): call it under ``np.errstate(divide="ignore", invalid="ignore")``, as
    :meth:`Lidar.measure` does.
    """
    k, S, B = origins.shape[0], origins.shape[1], beams.shape[1]
    T = ends.shape[1] // 2
    # (C-ordered: the views as real pairs below need it, whatever the inputs' layouts)
    pq = np.ascontiguousarray((ends - origins[:, None, :]) * rot[:, None, :])  # (k, 2T, S) ends in each sensor's frame
    dots = (pq.view(float).reshape(-1, 2) @ normals).reshape(k, 2 * T, S, B)  # p . n and r . n
    p_n, r_n = dots[:, :T], dots[:, T:]
    cross = (np.conjugate(pq[:, :T]) * pq[:, T:]).imag + own  # cross(p, r); NaN: never a hit
    denom = r_n - p_n
    # (a beam along the segment's line, denominator 0, gives +-inf or NaN: never a hit nearer than inf)
    t = np.divide(cross[..., None], denom, out=denom)
    hit = (p_n * r_n <= 0.0) & (t >= 0.0)
    # (np.where, then the reduction: on 64 copies twice as fast as a reduction with where=)
    best = np.minimum.reduce(np.where(hit, t, np.inf), axis=1) if T else np.full((k, S, B), np.inf)
    if circles.shape[1]:
        m = np.ascontiguousarray(((circles[:, :, 0] + 1j * circles[:, :, 1])[:, :, None] - origins[:, None, :]) * rot[:, None, :])  # (k, C, S)
        C = circles.shape[1]
        b = (m.view(float).reshape(-1, 2) @ beams).reshape(k, C, S, B)  # c . d
        out = (m * m.conjugate()).real - circles[:, :, 2:3] ** 2  # |c|^2 - r^2 >= 0: the sensor is outside
        disc = b * b - out[..., None]
        t = b - np.sqrt(np.maximum(disc, 0.0))
        hit = (disc >= 0.0) & (out[..., None] >= 0.0) & (t >= 0.0)
        np.minimum(best, np.minimum.reduce(np.where(hit, t, np.inf), axis=1), out=best)
    return np.minimum(best, float(max_range), out=best)


_CULL_FROM = 24  # with more scene segments than this, each copy casts against those on its neighbour list
_CULL_CIRCLES_FROM = 4  # ... and with more circles than this (measured on 256 copies of random, 3 followers)
_SKIN = 2.0  # [m] a copy's neighbour lists of scene segments and circles serve until a sensor has moved this far
_CHUNK = 64  # copies cast together (measured inside 256-copy steps of random: 64 at a time beat 32, 128 and 256)


class Lidar:
    """Range sensor model shared by every vehicle of a world, for one copy (:meth:`scan`) or many
    (:meth:`bind`, :meth:`set_scene`, :meth:`measure`: the :class:`Sensor` interface)."""

    name = "lidar"

    def __init__(self, config: LidarConfig | None = None):
        self.config = config if config is not None else LidarConfig()
        self._bearings = self.config.bearings()
        c, s = np.cos(self._bearings), np.sin(self._bearings)
        self._beams = np.array([c, s])  # (2, B) beam directions d in the sensor frame
        self._normals = np.array([-s, c])  # (2, B) their left normals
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
        """Ranges (k, S, n_beams) [m] in the copies ``copies`` (see :class:`Sensor`). Every vehicle's
        footprint is an obstacle to the others' beams; noise draws from each copy's generator in turn.
        Copies are cast ``_CHUNK`` at a time (the temporaries stay small: on 256 copies at once their
        fresh pages cost more than the arithmetic), those with nothing on their neighbour lists apart from
        the others (:meth:`_Bound.cast_groups`)."""
        bd = self._bound
        k, V = z.shape
        if V != bd.n_vehicles:
            raise ValueError(f"the lidar was bound to {bd.n_vehicles} vehicles, got {V}")
        ids = np.arange(bd.n_copies) if copies is None else np.asarray(copies).reshape(-1)
        out = np.empty((k, len(bd.sensors), self.size))
        us = u[:, bd.sensors]
        origins = z[:, bd.sensors] + bd.params.center_offset * us  # footprint centres of the sensing vehicles
        # many scene segments or circles: cast against those on neighbour lists (the ones near a sensor)
        cull = bd.seg_start.shape[1] > _CULL_FROM, bd.circles.shape[1] > _CULL_CIRCLES_FROM
        if any(cull):
            bd.update_lists(origins, ids, self.config.max_range)
        edges = bd.facing_edges(z, u, origins)  # (every copy's at once: elementwise, then cast in groups)
        with np.errstate(divide="ignore", invalid="ignore"):  # (_first_hits divides by zero for beams along a segment)
            for part in bd.cast_groups(ids, cull):
                out[part] = self._cast(edges[:, part], us[part], origins[part], part if copies is None else ids[part], cull)
        c = self.config
        if c.noise_std > 0.0:
            for j, copy in enumerate(ids.tolist()):
                rng = rngs[copy] if rngs is not None else None
                if rng is None:
                    raise ValueError("lidar.noise_std > 0 needs a numpy.random.Generator (rng)")
                out[j] = np.clip(out[j] + rng.normal(0.0, c.noise_std, out[j].shape), 0.0, c.max_range)
        return out

    def _cast(self, edges, us, origins, rows, cull: tuple[bool, bool]) -> np.ndarray:
        """Noise-free ranges of the copies ``rows`` (a slice of all copies, or an index array): the scene's
        segments and circles (those on the neighbour lists where ``cull`` says so) and, for each sensor,
        the two edges of every other vehicle's footprint that can face it, ``edges`` (their starts and
        ends: :meth:`_Bound.facing_edges`)."""
        va, vb = edges
        bd, c = self._bound, self.config
        circles = bd.near_circles(rows) if cull[1] else bd.circles[rows]
        if cull[0]:
            a, b, pad = bd.near_segments(rows)
        else:
            a, b, pad = bd.seg_start[rows], bd.seg_end[rows], bd.seg_pad[rows]
        k, M, S = len(a), a.shape[1], len(bd.sensors)
        T = M + va.shape[1]
        ends = np.empty((k, 2 * T, S), dtype=complex)
        ends[:, :M], ends[:, M:T], ends[:, T : T + M], ends[:, T + M :] = a[:, :, None], va, b[:, :, None], vb
        own = np.zeros((k, T, S))
        own[:, :M] = pad[:, :, None]
        return _first_hits(ends, own, origins, us.conjugate(), self._beams, self._normals, circles, c.max_range)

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
    """A lidar's per-copy scene arrays, padded to the most segments and circles of any copy (padding rows
    never hit: NaN in ``seg_pad`` and in the circles), and the vehicles' footprint."""

    def __init__(self, n_copies: int, params, n_vehicles: int, sensors: np.ndarray):
        self.n_copies, self.params, self.n_vehicles, self.sensors = n_copies, params, n_vehicles, sensors
        local = params.footprint_local()  # corners rear-right, front-right, front-left, rear-left
        self.corners = local[:, 0] + 1j * local[:, 1]
        self.middle = 0.5 * (local[0, 0] + local[1, 0])  # the footprint's centre along the vehicle
        # the facing edges, by the sensor's side of the vehicle: the front edge 1 -> 2 or the rear one 3 -> 0,
        # the left edge 2 -> 3 or the right one 0 -> 1; _edges[start or end, ahead of the middle?, on the
        # left?] = (that corner of the front/rear edge, that corner of the side edge)
        c = self.corners
        front = {True: (1, 2), False: (3, 0)}
        side = {True: (2, 3), False: (0, 1)}
        self._edges = np.array([[[[c[front[f][e]], c[side[lft][e]]] for lft in (False, True)] for f in (False, True)] for e in (0, 1)])
        self.others = np.array([[m for m in range(n_vehicles) if m != s] for s in sensors], dtype=int).reshape(len(sensors), -1)
        self.seg_start = np.zeros((n_copies, 0), dtype=complex)
        self.seg_end = np.zeros((n_copies, 0), dtype=complex)
        self.seg_pad = np.zeros((n_copies, 0))
        self.circles = np.zeros((n_copies, 0, 3))
        # neighbour lists (Verlet lists): per copy, the sensors' origins when its lists were made (NaN: make
        # them at the next cast), its segments and circles within the range + _SKIN of them (near first) and their counts
        self.near_at = np.full((n_copies, len(sensors)), np.nan, dtype=complex)
        self.near_order = np.zeros((n_copies, 0), dtype=int)
        self.near_count = np.zeros(n_copies, dtype=int)
        self.near_circle_order = np.zeros((n_copies, 0), dtype=int)
        self.near_circle_count = np.zeros(n_copies, dtype=int)

    def set_scene(self, copy: int, geometry: StaticGeometry) -> None:
        segs = geometry.segments[:, :, 0] + 1j * geometry.segments[:, :, 1]  # (M, 2) complex
        M, C = len(segs), len(geometry.circles)
        if M > self.seg_start.shape[1]:  # grow every copy's padding
            grow = M - self.seg_start.shape[1]
            self.seg_start = np.pad(self.seg_start, ((0, 0), (0, grow)))
            self.seg_end = np.pad(self.seg_end, ((0, 0), (0, grow)))
            self.seg_pad = np.pad(self.seg_pad, ((0, 0), (0, grow)), constant_values=np.nan)
            self.near_order = np.zeros((self.n_copies, M), dtype=int)
            self.near_at[:] = np.nan  # every list is made again
        if C > self.circles.shape[1]:
            self.circles = np.pad(self.circles, ((0, 0), (0, C - self.circles.shape[1]), (0, 0)), constant_values=np.nan)
            self.near_circle_order = np.zeros((self.n_copies, C), dtype=int)
            self.near_at[:] = np.nan
        self.seg_start[copy], self.seg_end[copy], self.seg_pad[copy] = 0.0, 0.0, np.nan
        self.seg_start[copy, :M], self.seg_end[copy, :M], self.seg_pad[copy, :M] = segs[:, 0], segs[:, 1], 0.0
        self.circles[copy] = np.nan
        self.circles[copy, :C] = geometry.circles
        self.near_at[copy] = np.nan

    def facing_edges(self, z: np.ndarray, u: np.ndarray, origins: np.ndarray) -> np.ndarray:
        """Starts ``[0]`` and ends ``[1]`` (2, k, 2 (V - 1), S) of the footprint edges that can face each
        sensor at ``origins`` (k, S), two per other vehicle: the front or the rear edge, and the left or the
        right one, on the sensor's side. A beam from outside a convex footprint enters it through an edge
        facing the sensor, so its first hit is on one of these (and the range is what all four edges give)."""
        zm, um = z[:, self.others], u[:, self.others]  # (k, S, V - 1)
        q = (origins[:, :, None] - zm) * um.conjugate()  # each sensor in each other vehicle's frame
        # (the sides as 0/1 indices: a bool array viewed as bytes; cheaper than arithmetic on bools)
        edges = self._edges[:, (q.real > self.middle).view(np.uint8), (q.imag > 0.0).view(np.uint8)]  # (2, k, S, V - 1, 2)
        ends = um[..., None] * edges + zm[..., None]
        k, S = origins.shape
        return ends.reshape(2, k, S, -1).transpose(0, 1, 3, 2)

    def update_lists(self, origins: np.ndarray, ids: np.ndarray, max_range: float) -> None:
        """Bring the neighbour lists of the copies ``ids`` up to date for sensors at ``origins`` (k, S): a
        copy's lists hold the scene segments and circles within ``max_range`` + ``_SKIN`` of its sensors
        where they were made, so they are made again once a sensor has moved more than ``_SKIN`` from
        there (until then every segment and circle within ``max_range`` of a sensor is on them)."""
        moved = ~(np.abs(origins - self.near_at[ids]) <= _SKIN).all(axis=1)  # (NaN: no list yet)
        if not moved.any():
            return
        ids, origins = ids[moved], origins[moved]
        circles = self.circles[ids]
        # (sensors on an outer axis; fmin: minimum's reduction runs ~4x slower over the NaN padding, which is NaN for every sensor alike)
        gap = np.fmin.reduce(np.abs(circles[:, None, :, 0] + 1j * circles[:, None, :, 1] - origins[:, :, None]), axis=1) - circles[:, :, 2]
        near = gap <= max_range + _SKIN  # (NaN padding is never near)
        self.near_circle_order[ids] = np.argsort(~near, axis=1, kind="stable")
        self.near_circle_count[ids] = near.sum(axis=1)
        a, b, pad = self.seg_start[ids], self.seg_end[ids], self.seg_pad[ids]
        ab = b[:, None, :] - a[:, None, :]
        rel = origins[:, :, None] - a[:, None, :]  # (k, S, M): sensors on an outer axis (reduced over cheaply)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.clip((rel * ab.conjugate()).real / (ab * ab.conjugate()).real, 0.0, 1.0)
        dist = np.abs(rel - t * ab)
        near = np.fmin.reduce(dist, axis=1) <= max_range + _SKIN  # (NaN for every sensor alike on padding: fmin, as above)
        near &= pad == 0.0
        self.near_order[ids] = np.argsort(~near, axis=1, kind="stable")  # (near first)
        self.near_count[ids] = near.sum(axis=1)
        self.near_at[ids] = origins

    def cast_groups(self, ids: np.ndarray, cull: tuple[bool, bool]) -> list:
        """The rows of ``ids`` (the copies measured) cast together, ``_CHUNK`` at a time: slices without
        neighbour lists (``cull`` all False); with them, index arrays, the copies with nothing on the lists
        in use (no scene segment where segments are culled, no circle where circles are; most copies, on
        ``random``) apart from the others: a cast packs its copies' lists to the longest, so one busy copy
        among them would have every copy test its padding."""
        k = len(ids)
        if not any(cull):
            return [slice(s, s + _CHUNK) for s in range(0, k, _CHUNK)]
        busy = np.zeros(k, dtype=bool)
        if cull[0]:
            busy |= self.near_count[ids] > 0
        if cull[1]:
            busy |= self.near_circle_count[ids] > 0
        return [g[s : s + _CHUNK] for g in (np.flatnonzero(~busy), np.flatnonzero(busy)) for s in range(0, len(g), _CHUNK)]

    def near_segments(self, rows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The starts, ends (k, Mn) and padding (NaN) of the segments on the neighbour lists of the copies
        ``rows`` (:meth:`update_lists`), packed to the most of any of them: every segment within the range
        of a sensor and maybe a few more (a segment out of range cannot be hit inside it, so the ranges
        are the same with or without them)."""
        ids = np.arange(self.n_copies)[rows]
        count = self.near_count[ids]
        Mn = int(count.max()) if len(count) else 0
        order = self.near_order[ids, :Mn]
        packed = np.where(np.arange(Mn)[None, :] < count[:, None], 0.0, np.nan)
        each = ids[:, None]
        return self.seg_start[each, order], self.seg_end[each, order], packed

    def near_circles(self, rows) -> np.ndarray:
        """The circles (k, Cn, 3) on the neighbour lists of the copies ``rows``, packed to the most of any
        of them (NaN rows: padding)."""
        ids = np.arange(self.n_copies)[rows]
        count = self.near_circle_count[ids]
        Cn = int(count.max()) if len(count) else 0
        out = self.circles[ids[:, None], self.near_circle_order[ids, :Cn]]
        out[np.arange(Cn)[None, :] >= count[:, None]] = np.nan
        return out
