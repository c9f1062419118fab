"""Seeded procedural scenarios: N followers (1-6), a formation from the shape library, a waypoint route,
obstacles on the route (the leader asks for a line to pass them), obstacle fields beside it, corridors
(planned narrow stretches with road boundaries).

Targets keep d_T_min on turns: every draw is checked on the leader paths of :mod:`fleet_env.formation.curved`
(through its formations and reconfigurations) and repaired by a wider leader turning radius (up to twice
eq. (30)'s) or rejected (:func:`turn_radius`).

Feasible by construction for the expert: field obstacles stay clear of the route by the nominal formation's
lateral reach plus R_v and a margin; everything closer to the route lies in a narrow zone that the leader
passes in line formation; every reconfiguration matrix is designed and certified (:func:`fleet_env.formation.design`).
Everything random is drawn from the generator passed to :meth:`RandomSpec.build` (the env's ``np_random``).
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from fleet_env import formation as fm
from fleet_env._validate import Bound, check_declared, declared, documented
from fleet_env.formation.curved import curved_clearance, scenario_formations
from fleet_env.scenarios.base import NarrowZone, Scenario, Waypoint, check_formation
from fleet_env.vehicle import VehicleParams
from fleet_env.world import Box, Circle, Polygon, Scene, Segment

_SHAPES = ("triangle", "line", "echelon", "diamond")
_ZONE_GAP = 60.0  # [m] between narrow stretches, beyond the formation's depth (the leader stays narrow if closer)


_SPACINGS = (5.0, 6.0)  # [m] along the path
_LATERALS = (2.5, 3.0)  # [m] sideways (capped so that l_m <= 6 m)
_D_MIN = 3.5  # [m] d_T_min between rear axles: two footprints (R_v = 1.18 m) plus room for tracking errors
_MAX_RATE = 0.6  # [m/s] bound on |h_i'|, |l_i'| for the designed matrices
_TABLE = Path(__file__).with_name("random_matrices.json")
_MAX_TURN = math.pi / 3  # [rad] the route's corners turn by at most this much
_RADIUS_FACTORS = (1.0, 1.5, 2.0)  # repairs: the leader turns this much wider than eq. (30) at most


def formation_key(shape: str, n: int, spacing: float, lateral: float, side: str) -> str:
    return f"{shape}|{n}|{spacing:g}|{lateral:g}|{side}"


def formation_params(shape: str, n: int, spacing: float, lateral: float, side: str):
    """The nominal formation of a draw and its narrow (line) counterpart."""
    arms = {"triangle": (n + 1) // 2, "echelon": n, "diamond": 1, "line": 1}[shape]
    lateral = min(lateral, 6.0 / arms)
    kwargs = {"spacing": spacing} if shape == "line" else {"spacing": spacing, "lateral": lateral}
    if shape == "echelon":
        kwargs["side"] = side
    return fm.make(shape, n, **kwargs), fm.line(n, spacing)


@functools.lru_cache(maxsize=512)
def turn_radius(key: str) -> float | None:
    """The leader's least turning radius [m] for a draw: eq. (30)'s r_c_min + l_m if every pair of targets
    (and each target and the leader) stays >= d_min on the turns of :mod:`fleet_env.formation.curved`
    (corners of up to ``_MAX_TURN``) through every formation and reconfiguration, else the first of
    ``_RADIUS_FACTORS`` times it that does (the repair); None if none does (the draw is rejected)."""
    shape, n, spacing, lateral, side = key.split("|")
    F, narrow = formation_params(shape, int(n), float(spacing), float(lateral), side)
    forms, mats = {"nominal": F}, {}
    if shape != "line":
        pair = _matrices(key)
        if pair is None:
            return None
        forms["narrow"] = narrow
        mats = {("nominal", "narrow"): pair[0], ("narrow", "nominal"): pair[1]}
    vehicle = VehicleParams()
    base = fm.leader_limits(list(forms.values()), vehicle.v_max, vehicle.r_c_min).r_c_min
    family = scenario_formations(forms, mats)
    for factor in _RADIUS_FACTORS:
        if curved_clearance(family, 1.0 / (factor * base), _MAX_TURN).distance >= _D_MIN:
            return factor * base
    return None


def design_pair(F, narrow):
    """Designed matrices nominal -> narrow and back (``design`` is deterministic); None if infeasible."""
    try:
        return (fm.design(F, narrow, _D_MIN, _MAX_RATE)[0], fm.design(narrow, F, _D_MIN, _MAX_RATE)[0])
    except fm.InfeasibleReconfiguration:
        return None


@functools.lru_cache(maxsize=1)
def _table() -> dict:
    """Matrices designed ahead of time for every discrete draw (see ``python -m fleet_env.scenarios.precompute``)."""
    if not _TABLE.exists():
        return {}
    return json.loads(_TABLE.read_text())


@functools.lru_cache(maxsize=512)
def _matrices(key: str):
    shape, n, spacing, lateral, side = key.split("|")
    F, narrow = formation_params(shape, int(n), float(spacing), float(lateral), side)
    if key in _table():
        entry = _table()[key]
        return None if entry is None else (np.asarray(entry[0]), np.asarray(entry[1]))
    return design_pair(F, narrow)  # not in the table: design now (slow for large N)


@documented
@dataclass(frozen=True)
class RandomSpec:
    """Options of the ``random`` scenario.

    Attributes:
        n_followers: number of followers.
        shapes: formation shapes to draw from.
        n_waypoints: (min, max) number of route legs.
        route_obstacles: at most this many obstacles on the route (each forces the narrow formation).
        field_obstacles: obstacles drawn beside the route (those too close to it are dropped).
        corridor_probability: chance of a corridor (two road boundaries) on one leg.
        leader_speed: the leader's cruise cap [m/s].
        horizon: episode length [steps]; None = from the route length and the leader's speed.
        field_clearance: margin [m] between a field obstacle and the outermost target's lane (beyond R_v).
        lane_obstacles: boxes placed on followers' own lanes (where an outer target will pass, a little
            inside it so that the follower swerves outwards), one per long enough leg at most.
        narrow: use the narrow formation (a line) where the nominal one cannot pass; False: the followers
            must avoid what lies on their lanes themselves.
        straight_probability: chance that a waypoint does not turn (else a turn of up to 60 deg).
        leg_lengths: (min, max) length [m] of the legs after the first.
    """

    seeded: ClassVar[bool] = True  # does build() draw from the generator?

    n_followers: int = declared(3, int, 1, 6)
    shapes: tuple[str, ...] = declared(_SHAPES, tuple, item=Bound(str, choices=_SHAPES), size=(1, 16))
    n_waypoints: tuple[int, int] = declared((2, 4), tuple, item=Bound(int, 1, 20), size=(2, 2), note="min <= max")
    route_obstacles: int = declared(2, int, 0, 10)
    field_obstacles: int = declared(8, int, 0, 64)
    corridor_probability: float = declared(0.3, float, 0.0, 1.0)
    leader_speed: float = declared(1.0, float, 0.01, 10.0, unit="m/s")
    horizon: int | None = declared(None, int, 1, 10**6, optional=True, unit="steps")
    field_clearance: float = declared(3.0, float, 0.0, 100.0, unit="m")
    lane_obstacles: int = declared(0, int, 0, 10)
    narrow: bool = declared(True, bool)
    straight_probability: float = declared(0.25, float, 0.0, 1.0)
    leg_lengths: tuple[float, float] = declared((30.0, 40.0), tuple, item=Bound(float, 5.0, 500.0, unit="m"), size=(2, 2),
                                                note="min <= max")

    def __post_init__(self) -> None:
        check_declared(self, "scenario_options")
        for name in ("n_waypoints", "leg_lengths"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"scenario_options.{name} must be (min, max) with min <= max, got {(lo, hi)!r}")

    @property
    def max_obstacles(self) -> int:
        """The most obstacles a layout can hold (the infos' obstacle rows are padded to it)."""
        return self.route_obstacles + self.field_obstacles + self.lane_obstacles

    # ------------------------------------------------------------------ pieces
    def _formation(self, rng, vehicle: VehicleParams, d_min: float):
        n = self.n_followers
        for _ in range(50):
            shape = self.shapes[int(rng.integers(len(self.shapes)))]
            spacing = _SPACINGS[int(rng.integers(len(_SPACINGS)))]
            lateral = _LATERALS[int(rng.integers(len(_LATERALS)))]
            side = ("left", "right")[int(rng.integers(2))] if shape == "echelon" else "-"
            F, narrow = formation_params(shape, n, spacing, lateral, side)
            try:
                check_formation(F, shape, vehicle, d_min, 0.3)
            except ValueError:
                continue
            key = formation_key(shape, n, spacing, lateral, side)
            radius = turn_radius(key)  # also None when no safe reconfiguration exists
            if radius is None:  # the targets cannot be kept apart on the route's turns: draw again
                continue
            if shape == "line":
                return shape, F, narrow, {}, radius
            pair = _matrices(key)
            return shape, F, narrow, {("nominal", "narrow"): pair[0], ("narrow", "nominal"): pair[1]}, radius
        raise RuntimeError("could not draw a feasible formation")  # pragma: no cover

    def _route(self, rng, n_legs: int):
        pts, heading = [np.zeros(2)], 0.0
        legs = []
        for k in range(n_legs):
            length = float(rng.uniform(*self.leg_lengths)) if k else float(rng.uniform(55.0, 65.0))
            end = pts[-1] + length * np.array([math.cos(heading), math.sin(heading)])
            legs.append((pts[-1].copy(), end.copy(), heading, length))
            pts.append(end)
            turn = 0.0 if rng.random() < self.straight_probability else float(rng.uniform(-_MAX_TURN, _MAX_TURN))
            heading += turn
        # each waypoint's heading is its leg's: the leader arrives straight and turns after it, in one
        # direction (a bisector heading makes it swerve out and back before the waypoint)
        waypoints = [Waypoint(float(b[0]), float(b[1]), float(h), 1.0 if k + 1 < len(legs) else 0.0) for k, (a, b, h, _) in enumerate(legs)]
        return tuple(waypoints), legs

    def build(self, rng: np.random.Generator) -> Scenario:
        if rng is None:
            raise ValueError("the random scenario needs a numpy Generator (reset(seed=...))")
        vehicle = VehicleParams()
        d_min = _D_MIN
        shape, F, narrow, mats, turn_r = self._formation(rng, vehicle, d_min)
        n_legs = int(rng.integers(self.n_waypoints[0], self.n_waypoints[1] + 1))
        route, legs = self._route(rng, n_legs)
        reach = float(np.max(np.abs(F[:, 1])))
        R_v = vehicle.enclosing_radius
        obstacles, zones, boundaries = [], [], []
        cum = np.concatenate([[0.0], np.cumsum([leg[3] for leg in legs])])
        used_legs = set()
        rear = float(-min(np.min(F[:, 0]), np.min(narrow[:, 0])))  # depth of the deeper formation [m]
        last_zone_end = -math.inf
        # obstacles on the route, in the middle of long legs
        use_narrow = shape != "line" and self.narrow  # a line is its own narrow formation
        if use_narrow:
            for k, (a, b, h, length) in enumerate(legs):
                if len(used_legs) >= self.route_obstacles or length < 30.0:
                    continue
                s_mid = cum[k] + length * float(rng.uniform(0.45, 0.6))
                too_late = s_mid + rear + 20.0 > cum[-1]  # the whole narrow formation must pass it before the end
                if s_mid < 45.0 or too_late or s_mid - last_zone_end < _ZONE_GAP + rear or rng.random() < 0.3:
                    continue
                t = (s_mid - cum[k]) / length
                c = a + t * (b - a) + float(rng.uniform(-0.5, 0.5)) * np.array([-math.sin(h), math.cos(h)])
                size = float(rng.uniform(1.0, 2.2))
                obstacles.append(Box((float(c[0]), float(c[1])), (size, size), float(rng.uniform(0, math.pi))))
                used_legs.add(k)
                last_zone_end = s_mid + 5.0
        # a corridor on a free leg: the narrow formation fits, the nominal does not
        corridor_rects = []
        if use_narrow and rng.random() < self.corridor_probability:
            free = [k for k, leg in enumerate(legs) if k not in used_legs and k > 0 and leg[3] >= 30.0]
            if free:
                k = free[int(rng.integers(len(free)))]
                a, b, h, length = legs[k]
                # the leader is still turning onto the leg for about turn radius x turn angle metres
                entry = 12.0 + (turn_r or 0.0) * abs(math.remainder(h - legs[k - 1][2], 2 * math.pi))
                s0, s1 = cum[k] + entry, cum[k] + length - 6.0
                if s0 - last_zone_end >= _ZONE_GAP + rear and s1 + rear + 20.0 <= cum[-1] and s1 - s0 >= 10.0:
                    half = 3.5
                    u, nrm = np.array([math.cos(h), math.sin(h)]), np.array([-math.sin(h), math.cos(h)])
                    p0, p1 = a + entry * u, a + (length - 6.0) * u
                    for side in (1.0, -1.0):
                        boundaries.append(Segment(tuple(p0 + side * half * nrm), tuple(p1 + side * half * nrm), 0.1))
                    zones.append(NarrowZone(float(s0), float(s1), "corridor"))
                    corridor_rects.append((p0, p1, half + 1.0))
        # obstacle field beside the route, clear of the formation's reach
        samples = np.concatenate([a + np.linspace(0.0, 1.0, max(2, int(length / 1.0)))[:, None] * (b - a) for a, b, _, length in legs])
        lo, hi = samples.min(axis=0) - 20.0, samples.max(axis=0) + 20.0
        for _ in range(self.field_obstacles):
            c = rng.uniform(lo, hi)
            kind = int(rng.integers(3))
            size = float(rng.uniform(0.8, 3.0))
            radius = size / math.sqrt(2) if kind != 1 else size / 2
            clear = reach + R_v + self.field_clearance + radius
            if np.min(np.linalg.norm(samples - c, axis=1)) < clear or np.linalg.norm(c) < 15.0 + rear:
                continue
            if any(_near_rect(c, p0, p1, w + radius) for p0, p1, w in corridor_rects):
                continue
            if any(np.linalg.norm(c - np.asarray(_centre(o))) < radius + 3.0 for o in obstacles):
                continue
            if kind == 0:
                obstacles.append(Box((float(c[0]), float(c[1])), (size, float(rng.uniform(0.8, 3.0))), float(rng.uniform(0, math.pi))))
            elif kind == 1:
                obstacles.append(Circle((float(c[0]), float(c[1])), size / 2))
            else:
                ang = np.sort(rng.uniform(0, 2 * math.pi, 5))
                pts = tuple((float(c[0] + size / 2 * math.cos(t)), float(c[1] + size / 2 * math.sin(t))) for t in ang)
                try:
                    obstacles.append(Polygon(pts))
                except ValueError:
                    pass
        obstacles += self._lane_obstacles(rng, F, legs, cum, rear, used_legs, obstacles)
        if not use_narrow:  # the nominal formation drives everything
            mats = {}
        formations = {"nominal": F, "narrow": narrow} if use_narrow else {"nominal": F}
        starts = tuple((float(h - 1.0), float(l), 0.0) for h, l in F)
        v_eff = min(self.leader_speed, fm.leader_limits(list(formations.values()), vehicle.v_max, vehicle.r_c_min).v_max)
        horizon = self.horizon or int(1.25 * float(cum[-1]) / v_eff / 0.1) + 300
        return Scenario(
            name="random",
            vehicle=vehicle,
            scene=Scene(obstacles=tuple(obstacles), boundaries=tuple(boundaries)),
            leader_start=(0.0, 0.0, 0.0),
            follower_starts=starts,
            formations=formations,
            nominal="nominal",
            narrow="narrow" if use_narrow else None,
            matrices={key: np.asarray(A) for key, A in mats.items()},
            route=route,
            zones=tuple(zones),
            horizon=horizon,
            d_min=d_min,
            leader_speed=self.leader_speed,
            max_rate=_MAX_RATE,
            leader_turn_radius=turn_r,
            extra={"shape": shape},
        )


    def _lane_obstacles(self, rng, F, legs, cum, rear, used_legs, placed) -> list:
        """Boxes on the outermost followers' lanes, mid-leg on legs without a route obstacle, 0.3-0.6 m
        inside the lane (so that the follower keeps the outer side), clear of the other obstacles."""
        out = []
        if self.lane_obstacles == 0 or len(F) == 0:
            return out
        outer = int(np.argmax(np.abs(F[:, 1])))
        l = float(F[outer, 1])
        if abs(l) < 1e-9:  # a line: every lane is the leader's
            return out
        for k, (a, b, h, length) in enumerate(legs):
            if len(out) >= self.lane_obstacles or k in used_legs or length < 25.0:
                continue
            s_mid = cum[k] + length * float(rng.uniform(0.45, 0.6))
            if s_mid < 45.0 or s_mid + rear + 20.0 > cum[-1]:
                continue
            t = (s_mid - cum[k]) / length
            inside = math.copysign(float(rng.uniform(0.3, 0.6)), -l)
            c = a + t * (b - a) + (l + inside) * np.array([-math.sin(h), math.cos(h)])
            if any(np.linalg.norm(c - np.asarray(_centre(o))) < 6.0 for o in placed + out):
                continue
            size = float(rng.uniform(1.0, 1.6))
            out.append(Box((float(c[0]), float(c[1])), (size, size), float(rng.uniform(0, math.pi))))
        return out


def _centre(ob):
    if isinstance(ob, Polygon):
        return tuple(np.mean(np.asarray(ob.vertices), axis=0))
    return ob.center


def _near_rect(c, p0, p1, w) -> bool:
    d = p1 - p0
    t = float(np.clip(np.dot(c - p0, d) / np.dot(d, d), -0.2, 1.2))
    return float(np.linalg.norm(p0 + t * d - c)) < w
