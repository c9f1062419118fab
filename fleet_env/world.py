"""The physical world: a pymunk 7 Space of static obstacles and one kinematic body per vehicle.

A :class:`Scene` describes the static geometry as data (boxes, circles, convex polygons, road-boundary
segments). :class:`World` builds a fresh ``pymunk.Space`` from it on every :meth:`World.reset` (pymunk caches
contact state, so a Space is never reused across episodes).

One physics step (:meth:`World.step`):

1. the commands are clipped and integrated exactly along arcs by :func:`fleet_env.vehicle.step`
   (the only kinematics in the project);
2. each vehicle's kinematic body gets the linear and angular velocity that carries it to its new pose in
   one ``space.step(dt)``; pymunk reports every overlap through ``space.on_collision`` callbacks
   (vehicle-obstacle and vehicle-vehicle: which vehicles, which obstacle, where);
3. collision response: a vehicle whose new pose touches an obstacle or another vehicle is *held*: it is
   put back at its last free pose and its speed and steering are set to zero. Holding can free a vehicle's
   old spot only for vehicles that are also held, so the check repeats until no held vehicle overlaps
   anything. A vehicle therefore never ends a step inside an obstacle or another vehicle.

Many worlds can share one Space (:class:`SharedSpace`, up to 32: the batched engine's copies): each
world's shapes carry its own collision category, so worlds never touch, and one batched velocity update
(``pymunk.batch``) and one ``space.step`` move all of them. A world alone builds a fresh Space of its own
at every reset.

What a contact means for an episode (termination, penalty) is the caller's decision; the world only
reports it.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

import numpy as np
import pymunk
import pymunk.batch as pmb

from fleet_env import vehicle as vm
from fleet_env._validate import all_finite, finite_floats
from fleet_env._validate import point as _point
from fleet_env._validate import positive as _positive

_OBSTACLE = 1  # pymunk collision types
_VEHICLE = 2


@dataclass(frozen=True)
class Box:
    """Rectangle of ``size = (w, h)`` [m] centred at ``center`` [m], rotated by ``angle`` [rad]."""

    center: tuple[float, float]
    size: tuple[float, float]
    angle: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _point("Box.center", self.center))
        w, h = _point("Box.size", self.size)
        _positive("Box.size[0]", w), _positive("Box.size[1]", h)
        object.__setattr__(self, "size", (w, h))
        if not math.isfinite(float(self.angle)):
            raise ValueError(f"Box.angle must be finite, got {self.angle!r}")

    def vertices(self) -> np.ndarray:
        w, h = self.size
        local = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
        c, s = math.cos(self.angle), math.sin(self.angle)
        return local @ np.array([[c, s], [-s, c]]) + np.asarray(self.center)


@dataclass(frozen=True)
class Circle:
    """Disc of ``radius`` [m] centred at ``center`` [m]."""

    center: tuple[float, float]
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _point("Circle.center", self.center))
        object.__setattr__(self, "radius", _positive("Circle.radius", self.radius))


@dataclass(frozen=True)
class Polygon:
    """Convex polygon from its ``vertices`` [m] (any winding; stored counter-clockwise)."""

    vertices: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        pts = np.asarray(self.vertices, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3 or not np.all(np.isfinite(pts)):
            raise ValueError(f"Polygon.vertices must be >= 3 finite (x, y) points, got {self.vertices!r}")
        edges = np.roll(pts, -1, axis=0) - pts
        cross = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
        if np.all(cross < 0):
            pts = pts[::-1]
        elif not np.all(cross > 0):
            raise ValueError("Polygon.vertices must describe a strictly convex polygon (split concave shapes)")
        object.__setattr__(self, "vertices", tuple(map(tuple, pts.tolist())))


@dataclass(frozen=True)
class Segment:
    """Road boundary from ``a`` to ``b`` [m], a capsule of ``radius`` [m]."""

    a: tuple[float, float]
    b: tuple[float, float]
    radius: float = 0.05

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _point("Segment.a", self.a))
        object.__setattr__(self, "b", _point("Segment.b", self.b))
        if self.a == self.b:
            raise ValueError("Segment.a and Segment.b must differ")
        object.__setattr__(self, "radius", _positive("Segment.radius", self.radius))


Obstacle = Box | Circle | Polygon


@dataclass(frozen=True)
class Scene:
    """Static geometry of a world: obstacles (index = obstacle id in contacts) and road boundaries."""

    obstacles: tuple[Obstacle, ...] = ()
    boundaries: tuple[Segment, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        object.__setattr__(self, "boundaries", tuple(self.boundaries))
        for i, ob in enumerate(self.obstacles):
            if not isinstance(ob, (Box, Circle, Polygon)):
                raise ValueError(f"scene.obstacles[{i}] must be a Box, Circle or Polygon, got {type(ob).__name__}")
        for i, seg in enumerate(self.boundaries):
            if not isinstance(seg, Segment):
                raise ValueError(f"scene.boundaries[{i}] must be a Segment, got {type(seg).__name__}")

    @staticmethod
    def boundary_polyline(points, radius: float = 0.05) -> tuple[Segment, ...]:
        """Segments joining consecutive ``points`` (a road edge)."""
        pts = [tuple(p) for p in points]
        return tuple(Segment(a, b, radius) for a, b in zip(pts[:-1], pts[1:]))


@dataclass(frozen=True)
class StaticGeometry:
    """Scene geometry as the primitives a ray meets, for vectorised sensing (see :mod:`fleet_env.sensors`).

    ``segments`` (S, 2, 2): polygon and box edges and the two straight sides of every road-boundary capsule;
    ``circles`` (C, 3) rows (x, y, r): circular obstacles and the end caps of the capsules.
    """

    segments: np.ndarray
    circles: np.ndarray

    @classmethod
    def from_scene(cls, scene: Scene) -> "StaticGeometry":
        segs, circles = [], []
        for i, ob in enumerate(scene.obstacles):
            if isinstance(ob, Circle):
                circles.append((*ob.center, ob.radius))
            else:
                pts = ob.vertices() if isinstance(ob, Box) else np.asarray(ob.vertices)
                for a, b in zip(pts, np.roll(pts, -1, axis=0)):
                    segs.append((a, b))
        for seg in scene.boundaries:
            a, b = np.asarray(seg.a), np.asarray(seg.b)
            e = b - a
            nrm = np.array([-e[1], e[0]]) / np.linalg.norm(e) * seg.radius
            segs += [(a + nrm, b + nrm), (a - nrm, b - nrm)]
            circles += [(*seg.a, seg.radius), (*seg.b, seg.radius)]
        return cls(
            segments=np.asarray(segs, dtype=float).reshape(-1, 2, 2),
            circles=np.asarray(circles, dtype=float).reshape(-1, 3),
        )


@dataclass(frozen=True)
class Contact:
    """One contact found in a step.

    Attributes:
        kind: ``"obstacle"`` (``other`` = obstacle index; road boundary ``k`` has index
            ``len(scene.obstacles) + k``) or ``"vehicle"`` (``other`` = the other vehicle's index).
        vehicle: index of the vehicle.
        other: see ``kind``.
        point: a contact point (x, y) [m] in the world frame, at the pose the vehicle tried to reach.
    """

    kind: str
    vehicle: int
    other: int
    point: tuple[float, float]


@dataclass
class StepResult:
    """What one :meth:`World.step` did: the contacts and which vehicles were held (boolean (N,))."""

    contacts: list[Contact] = field(default_factory=list)
    held: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))


class World:
    """Vehicles and static obstacles in a pymunk Space; state is the numpy arrays ``pose``, ``v``, ``gamma``.

    Args:
        scene: the static geometry.
        params: vehicle parameters (one model for every vehicle).
        dt: physics step [s] (the paper's T_s = 0.1 s by default).
        shared: a :class:`SharedSpace` to live in (slot ``slot``), moved with the other worlds there by
            :meth:`SharedSpace.move`; None: a Space of its own, rebuilt at every reset.
    """

    def __init__(self, scene: Scene, params: vm.VehicleParams | None = None, dt: float = vm.T_S,
                 shared: "SharedSpace | None" = None, slot: int = 0):
        self.scene = scene
        self.params = params if params is not None else vm.VehicleParams()
        self.dt = _positive("dt", dt)
        self.geometry = StaticGeometry.from_scene(scene)
        if shared is None and slot != 0:
            raise ValueError(f"slot is a place in a shared Space; a world of its own has slot 0, got {slot!r}")
        self._shared, self._slot = shared, int(slot)
        self._home: SharedSpace | None = None  # the SharedSpace holding this world's shapes and state (after reset)
        self._start = (np.zeros((0, 3)), np.zeros(0), np.zeros(0))  # the state before the first reset
        self._bodies: list[pymunk.Body] = []
        self._shapes: list[pymunk.Shape] = []
        self._static: list[pymunk.Shape] = []
        self._contacts: list[Contact] = []

    @property
    def n_vehicles(self) -> int:
        return len(self.pose)

    @property
    def home(self) -> "SharedSpace | None":
        """The :class:`SharedSpace` that holds this world after reset (its own, or the one it shares)."""
        return self._home

    # the state (N, 3) and (N,), copies of this world's rows of its SharedSpace's arrays (where it lives)
    pose = property(lambda self: self._state(0), lambda self, value: self._home.pose.__setitem__(self._slot, value))
    v = property(lambda self: self._state(1), lambda self, value: self._home.v.__setitem__(self._slot, value))
    gamma = property(lambda self: self._state(2), lambda self, value: self._home.gamma.__setitem__(self._slot, value))

    def _state(self, k: int) -> np.ndarray:
        if self._home is None:  # before its first reset, or taken out of a shared Space: as it was last
            return self._start[k].copy()
        return (self._home.pose, self._home.v, self._home.gamma)[k][self._slot].copy()

    @property
    def space(self) -> pymunk.Space | None:
        """The pymunk Space holding this world (None before :meth:`reset`)."""
        return None if self._home is None else self._home.space

    # ------------------------------------------------------------------ building
    def _build_space(self, pose: np.ndarray, v: np.ndarray, gamma: np.ndarray) -> None:
        if self._home is not None:
            self._home.detach(self)
        self._home = self._shared if self._shared is not None else SharedSpace(self.dt)
        self._home.attach(self, self._slot, pose, v, gamma)
        # the obstacles hang on a static body of this world's own (pymunk's Space.static_body keeps every
        # shape ever attached to it: a Space shared across episodes would grow without bound)
        space, static = self._home.space, pymunk.Body(body_type=pymunk.Body.STATIC)
        category = pymunk.ShapeFilter(categories=1 << self._slot, mask=1 << self._slot)
        shapes = []
        n_obs = len(self.scene.obstacles)
        for i, ob in enumerate(self.scene.obstacles):
            if isinstance(ob, Circle):
                shape = pymunk.Circle(static, ob.radius, offset=ob.center)
            else:
                verts = ob.vertices() if isinstance(ob, Box) else np.asarray(ob.vertices)
                shape = pymunk.Poly(static, [tuple(p) for p in verts])
            shape.obstacle_id = i
            shapes.append(shape)
        for k, seg in enumerate(self.scene.boundaries):
            shape = pymunk.Segment(static, seg.a, seg.b, seg.radius)
            shape.obstacle_id = n_obs + k
            shapes.append(shape)
        for shape in shapes:
            shape.collision_type, shape.filter = _OBSTACLE, category
        self._bodies, self._shapes = [], []
        local = [tuple(p) for p in self.params.footprint_local()]
        for i, (x, y, th) in enumerate(pose):
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            body.position = (x, y)  # placement at build time only; steps move bodies by velocity
            body.angle = th
            body.row = i  # this vehicle's row in the world's arrays
            shape = pymunk.Poly(body, local)
            shape.collision_type = _VEHICLE
            shape.vehicle_id, shape.world = i, self
            shape.filter = pymunk.ShapeFilter(group=i + 1, categories=1 << self._slot, mask=1 << self._slot)  # not its own body
            space.add(body, shape)
            self._bodies.append(body)
            self._shapes.append(shape)
        space.add(static, *shapes)
        self._static = [static, *shapes]
        self._body_ids = None
        self._home.changed()

    def _ids(self) -> list[tuple[int, int]]:
        """(pymunk id, row) of each vehicle's body, for the Space's batched updates (ids are addresses:
        found again after unpickling)."""
        if self.__dict__.get("_body_ids") is None:
            self._body_ids = [(b.id, b.row) for b in self._bodies]
        return self._body_ids

    def __getstate__(self):
        return {**self.__dict__, "_body_ids": None}

    def _parts(self) -> list:
        """Everything this world added to its Space (to take it out again)."""
        return [*self._static, *self._shapes, *self._bodies]

    def reset(self, pose, v=None, gamma=None) -> None:
        """Place the vehicles at ``pose`` (N, 3) and rebuild the world's part of its Space from the scene
        (a Space of its own: a new one).

        Raises ValueError naming the vehicle if a start pose overlaps an obstacle or another vehicle.
        """
        pose = np.array(pose, dtype=float)
        if pose.ndim != 2 or pose.shape[1] != 3 or not np.all(np.isfinite(pose)):
            raise ValueError(f"pose must be a finite (N, 3) array of (x, y, theta), got shape {pose.shape}")
        n = len(pose)
        v = np.zeros(n) if v is None else np.broadcast_to(np.asarray(v, float), (n,)).copy()
        gamma = np.zeros(n) if gamma is None else np.broadcast_to(np.asarray(gamma, float), (n,)).copy()
        self._build_space(pose, v, gamma)
        for shape in self._shapes:
            shape.cache_bb()
        for i, shape in enumerate(self._shapes):
            for hit in self.space.shape_query(shape):
                other = hit.shape
                if getattr(other, "collision_type", None) == _OBSTACLE:
                    raise ValueError(f"vehicle {i} starts inside obstacle {other.obstacle_id}")
                if getattr(other, "collision_type", None) == _VEHICLE:
                    raise ValueError(f"vehicle {i} starts overlapping vehicle {other.vehicle_id}")

    # ------------------------------------------------------------------ stepping
    def step(self, v_cmd, gamma_cmd) -> StepResult:
        """Apply commands (N,) (arrays, or lists of floats) for one step of ``dt``; returns the contacts and
        the held vehicles."""
        if self.space is None:
            raise RuntimeError("World.step() called before World.reset()")
        n = self.n_vehicles
        if not (type(v_cmd) is list and type(gamma_cmd) is list and len(v_cmd) == n == len(gamma_cmd) and finite_floats(v_cmd + gamma_cmd)):
            v_cmd = np.asarray(v_cmd, dtype=float)  # lists of n finite numbers (the env's) go on as they are
            gamma_cmd = np.asarray(gamma_cmd, dtype=float)
            if v_cmd.shape != (n,) or gamma_cmd.shape != (n,):
                v_cmd, gamma_cmd = np.broadcast_to(v_cmd, (n,)), np.broadcast_to(gamma_cmd, (n,))
            if not (all_finite(v_cmd) and all_finite(gamma_cmd)):
                bad = np.flatnonzero(~(np.isfinite(v_cmd) & np.isfinite(gamma_cmd)))
                raise ValueError(f"non-finite command for vehicle(s) {bad.tolist()}")
        new_pose, v, gamma = vm.step(self.pose, self.v, self.gamma, v_cmd, gamma_cmd, self.params, self.dt)
        return self.move(new_pose, v, gamma)

    def move(self, new_pose: np.ndarray, v: np.ndarray, gamma: np.ndarray) -> StepResult:
        """Carry every vehicle to ``new_pose`` (N, 3), the end of its exact arc under the applied (v, gamma)
        (N,) (:func:`fleet_env.vehicle.step`, which the caller has run): the contacts, collision response,
        and the new state (``pose``, ``v``, ``gamma``). A world sharing its Space with others moves with
        them (:meth:`SharedSpace.move`)."""
        if self._home is None or self._home.worlds != {self._slot: self}:
            raise RuntimeError("World.move() needs a world alone in its Space after reset(); worlds in one SharedSpace move together")
        found = self._home.move(new_pose[None], v[None], gamma[None])
        return found[0] if found else StepResult(contacts=[], held=np.zeros(self.n_vehicles, dtype=bool))

    def _settle(self, old_pose: np.ndarray) -> StepResult:
        """After a step with contacts (the new state in place): collision response, held vehicles back at
        ``old_pose`` with v = gamma = 0."""
        contacts = self._contacts
        self._contacts = []
        held = np.zeros(len(old_pose), dtype=bool)
        for c in contacts:
            held[c.vehicle] = True
        self._hold(held, old_pose, contacts)
        self.pose = np.where(held[:, None], old_pose, self.pose)
        self.v, self.gamma = np.where(held, 0.0, self.v), np.where(held, 0.0, self.gamma)
        return StepResult(contacts=contacts, held=held)

    def _hold(self, held: np.ndarray, old_pose: np.ndarray, contacts: list[Contact]) -> None:
        """Put held vehicles back at their last free pose; repeat while that uncovers new overlaps.

        A vehicle whose new pose overlaps a held vehicle's old pose is held too, and that contact is
        appended to ``contacts``.
        """
        pending = np.flatnonzero(held)
        while len(pending):
            for i in pending:
                body = self._bodies[i]
                body.position = tuple(old_pose[i, :2])  # collision response: back to the last free pose
                body.angle = float(old_pose[i, 2])
                self.space.reindex_shapes_for_body(body)
            newly = []
            for i in pending:
                for hit in self.space.shape_query(self._shapes[i]):
                    j = getattr(hit.shape, "vehicle_id", None)
                    if j is not None and j != i and not held[j]:
                        held[j] = True
                        newly.append(j)
                        pts = hit.contact_point_set.points
                        point = (float(pts[0].point_a[0]), float(pts[0].point_a[1])) if pts else (math.nan, math.nan)
                        contacts.append(Contact("vehicle", int(j), int(i), point))
                        contacts.append(Contact("vehicle", int(i), int(j), point))
            pending = np.asarray(newly, dtype=int)
        for i in np.flatnonzero(held):
            self._bodies[i].velocity = (0.0, 0.0)
            self._bodies[i].angular_velocity = 0.0

    # ------------------------------------------------------------------ queries
    def vehicle_filter(self, i: int) -> pymunk.ShapeFilter:
        """Shape filter that excludes vehicle ``i``'s own body (for ray casts from inside it) and the
        other worlds of a shared Space."""
        return pymunk.ShapeFilter(group=i + 1, categories=1 << self._slot, mask=1 << self._slot)


class SharedSpace:
    """One pymunk Space for the worlds of up to :attr:`SLOTS` copies (slot ``j``: collision category bit
    ``j``, so the worlds never touch), all with the same number of vehicles and the same step ``dt``.

    :meth:`move` moves every world at once: one ``pymunk.batch`` velocity update and one ``space.step``,
    then collision response in the worlds that had a contact. Contacts (as a set: their order may differ),
    collision response and poses are exactly those of each world alone in a Space of its own (the same
    shapes at the same coordinates: other worlds are filtered out before any narrow-phase test).
    """

    SLOTS = 32  # pymunk's collision categories: 32 bits
    _FIELDS = pmb.BodyFields.VELOCITY | pmb.BodyFields.ANGULAR_VELOCITY

    def __init__(self, dt: float):
        self.dt = _positive("dt", dt)
        self.worlds: dict[int, World] = {}
        self.renew()
        self.pose = self.v = self.gamma = None  # the worlds' state (SLOTS, V, 3), (SLOTS, V): row = slot
        self.touched: set[int] = set()  # slots with a contact in this step
        self._order = None  # the bodies' rows in move()'s (slot, vehicle) arrays, in the Space's own order
        self._vel = None  # move()'s velocity rows (slot, vehicle), and a zero row for static bodies

    def attach(self, world: World, slot: int, pose: np.ndarray, v: np.ndarray, gamma: np.ndarray) -> None:
        """Give ``world`` slot ``slot`` (a world already there is taken out) and its state."""
        if not (isinstance(slot, int) and 0 <= slot < self.SLOTS):
            raise ValueError(f"slot must be an integer in [0, {self.SLOTS}), got {slot!r}")
        if world.dt != self.dt:
            raise ValueError(f"a world with dt = {world.dt} cannot share a Space stepped at dt = {self.dt}")
        if self.pose is None or (not self.worlds and self.pose.shape[1] != len(pose)):
            n = len(pose)
            self.pose, self.v, self.gamma = np.zeros((self.SLOTS, n, 3)), np.zeros((self.SLOTS, n)), np.zeros((self.SLOTS, n))
        if self.pose.shape[1] != len(pose):
            raise ValueError(f"the worlds of one SharedSpace have {self.pose.shape[1]} vehicles each, got {len(pose)}")
        old = self.worlds.get(slot)
        if old is not None and old is not world:
            self.detach(old)
        self.worlds[slot] = world
        self.pose[slot], self.v[slot], self.gamma[slot] = pose, v, gamma

    def detach(self, world: World) -> None:
        """Take ``world``'s shapes and bodies out of the Space."""
        if self.worlds.get(world._slot) is world:
            world._start = (world.pose, world.v, world.gamma)  # (its state stays readable)
            self.space.remove(*world._parts())
            del self.worlds[world._slot]
            world._home = None
            self._order = None

    def changed(self) -> None:
        """Bodies were added or removed: their order in the Space is read again before the next move."""
        self._order = None

    def renew(self) -> None:
        """A fresh pymunk Space, with no world (a world of its own rebuilds its Space at every reset)."""
        self.space = pymunk.Space()
        self.space.on_collision(_VEHICLE, _OBSTACLE, pre_solve=_on_obstacle)
        self.space.on_collision(_VEHICLE, _VEHICLE, pre_solve=_on_vehicle)
        for world in list(self.worlds.values()):
            world._home = None
        self.worlds, self.pose, self._order = {}, None, None

    def _rows(self, n_vehicles: int) -> np.ndarray:
        """Each body's row in :meth:`move`'s velocity array, in the Space's own order, every body of the
        Space included (static ones: a row of zeros): ``set_space_bodies`` reads one record per body,
        with no bound on the buffer."""
        if self._order is None:
            buf = self._buffer("_ids_buf")
            buf.clear()
            pmb.get_space_bodies(self.space, pmb.BodyFields.BODY_ID, buf)
            row = {i: r + n_vehicles * w._slot for w in self.worlds.values() for i, r in w._ids()}
            zero = n_vehicles * self.SLOTS
            self._order = np.array([row.get(i, zero) for i in np.frombuffer(buf.int_buf(), dtype=np.uintp).tolist()], dtype=int)
        return self._order

    def move(self, new_pose: np.ndarray, v: np.ndarray, gamma: np.ndarray) -> dict[int, StepResult]:
        """Carry the vehicles of slots 0 .. k - 1 (every slot in use) to ``new_pose`` (k, V, 3) with
        ``v``, ``gamma`` (k, V) applied (see :meth:`World.move`); the results of the worlds that had a
        contact, by slot (the others moved freely)."""
        k, V = new_pose.shape[:2]
        if len(self.worlds) != k or (k and max(self.worlds) != k - 1):  # (distinct slots: 0 .. k - 1 exactly)
            raise ValueError(f"move() carries the worlds of slots 0 .. {k - 1}; the Space holds slots {sorted(self.worlds)}")
        old = self.pose[:k].copy()
        # Velocities that carry each body from its pose to the exact arc end pose in one step. The body sits
        # at the old pose up to pymunk's rounding of p + v dt (~1e-16 m per step, not compounding: each step
        # aims at the exact pose again), so the pose arrays stand in for reading every body back.
        inv_dt = 1.0 / self.dt
        vel = self._vel
        if vel is None or len(vel) != self.SLOTS * V + 1:
            vel = self._vel = np.zeros((self.SLOTS * V + 1, 3))  # rows past k V (and the last: static bodies) stay zero
        d = (new_pose - old).reshape(-1, 3)
        vel[: k * V, :2] = d[:, :2] * inv_dt
        vel[: k * V, 2] = vm.wrap_angle(d[:, 2]) * inv_dt
        vel[k * V : -1] = 0.0
        buf = self._buffer("_vel_buf")
        buf.set_float_buf(vel[self._rows(V)].data.cast("B"))  # (a fancy index: a fresh C-ordered array)
        pmb.set_space_bodies(self.space, self._FIELDS, buf)
        self.touched = set()
        self.space.step(self.dt)
        self.pose[:k], self.v[:k], self.gamma[:k] = new_pose, v, gamma
        if not self.touched:
            return {}
        return {j: self.worlds[j]._settle(old[j]) for j in sorted(self.touched)}

    @staticmethod
    def _buffer(name: str) -> pmb.Buffer:
        """One pymunk.batch Buffer per use and thread, kept for the process: pymunk 7.4 never frees a
        Buffer (a new one per call, or per episode, grows memory without bound)."""
        buf = getattr(_BUFFERS, name, None)
        if buf is None:
            buf = pmb.Buffer()
            setattr(_BUFFERS, name, buf)
        return buf

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_order"] = None  # body ids are addresses: found again after unpickling
        return state


_BUFFERS = threading.local()  # SharedSpace._buffer's


def _on_obstacle(arbiter, space, data) -> None:
    veh, obs = arbiter.shapes
    if veh.collision_type != _VEHICLE:
        veh, obs = obs, veh
    veh.world._contacts.append(Contact("obstacle", veh.vehicle_id, obs.obstacle_id, _arbiter_point(arbiter)))
    veh.world._home.touched.add(veh.world._slot)


def _on_vehicle(arbiter, space, data) -> None:
    a, b = arbiter.shapes
    point = _arbiter_point(arbiter)
    a.world._contacts.append(Contact("vehicle", a.vehicle_id, b.vehicle_id, point))
    a.world._contacts.append(Contact("vehicle", b.vehicle_id, a.vehicle_id, point))
    a.world._home.touched.add(a.world._slot)


def _arbiter_point(arbiter) -> tuple[float, float]:
    points = arbiter.contact_point_set.points
    if not points:
        return (math.nan, math.nan)
    p = points[0].point_a
    return float(p[0]), float(p[1])
