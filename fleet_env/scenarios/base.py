"""Scenario data: what an episode is made of (vehicles, scene, route, formations, matrices, horizon)."""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from fleet_env import formation as fm
from fleet_env._validate import Bound, check_declared, declared, documented, required
from fleet_env.vehicle import T_S, VehicleParams
from fleet_env.world import Scene


#: the bounds of a user-built layout: positions within +-MAX_COORD m, a route of at most MAX_WAYPOINTS waypoints
#: and MAX_ROUTE m (the leader's recorded path grows with the route: 1e6 m took a GB at reset)
MAX_COORD, MAX_WAYPOINTS, MAX_ROUTE, MAX_FOLLOWERS = 1e5, 1000, 2e5, 64
_POSE_ITEM = Bound(float, -MAX_COORD, MAX_COORD)


@documented
@dataclass(frozen=True)
class Waypoint:
    """A leader waypoint: pose (x, y [m], theta [rad]) and set-point speed v [m/s] (SPEC 5)."""

    x: float = required(float, -MAX_COORD, MAX_COORD, unit="m")
    y: float = required(float, -MAX_COORD, MAX_COORD, unit="m")
    theta: float = required(float, -1e3, 1e3, unit="rad")
    v: float = required(float, 0.0, 100.0, unit="m/s")

    def __post_init__(self) -> None:
        check_declared(self, "waypoint")


@dataclass(frozen=True)
class NarrowZone:
    """A stretch of the route [s_start, s_end] (route arc length, m) that the nominal formation cannot pass;
    the leader asks for the narrow formation before it and restores the nominal one once the rearmost
    target is past it. ``reason`` names the obstacle or corridor."""

    s_start: float = required(float, -MAX_ROUTE, MAX_ROUTE, unit="m")
    s_end: float = required(float, -MAX_ROUTE, MAX_ROUTE, unit="m")
    reason: str = declared("", str)

    def __post_init__(self) -> None:
        check_declared(self, "zone")
        if self.s_end < self.s_start:
            raise ValueError(f"zone.s_end must be >= zone.s_start, got [{self.s_start}, {self.s_end}]")


@documented
@dataclass(frozen=True, eq=False)
class Scenario:
    """A fully specified episode layout.

    Attributes:
        name: scenario name.
        vehicle: vehicle parameters (shared by every vehicle).
        scene: static obstacles and road boundaries.
        leader_start: leader pose (x, y, theta).
        follower_starts: (N,) follower poses.
        formations: name -> (N, 2) formation.
        nominal: formation used on a clear route; narrow: formation asked for in narrow zones (or None).
        matrices: (from, to) -> reconfiguration matrix (certified for d_min at construction).
        route: the leader's waypoints.
        zones: planned narrow stretches of the route (corridors); obstacles on the route add their own.
        horizon: episode length [steps].
        d_min: authorised minimum inter-target distance d_T_min [m].
        dt: sample time T_s [s].
        leader_speed: the leader's cruise cap [m/s] (the leader limits of eq. (29) may lower it).
        waypoint_threshold: the leader switches to the next waypoint within this distance [m].
        lookahead: route distance [m] ahead of the leader at which a narrow stretch is detected.
        min_leader_speed: a formation whose leader bound (eq. (29)) is below this is infeasible [m/s].
        max_rate: formation-rate bound used when a matrix is designed [m/s].
        sfr_tolerance: a reconfiguration is complete when |E| <= this [m]; the targets then snap onto the
            new formation (a jump of at most this much).
        leader_turn_radius: the leader's least turning radius [m] outside obstacle avoidance, when it must
            be wider than eq. (30)'s r_c_min + l_m to keep the targets apart on turns (see
            :mod:`fleet_env.formation.curved`); None: eq. (30).
        steering_margin: the leader limits of eq. (29)-(30) are computed for r_c_min times this, and the
            SFR's clock keeps every target's curvature within 1 / (steering_margin r_c_min) while the
            formation changes (:mod:`fleet_env.formation.clock`): a follower on its target keeps this share
            of its steering for corrections (a choice where the paper is silent).
    """

    name: str = required(str)
    vehicle: VehicleParams = dataclasses.field(metadata={"section": VehicleParams})
    scene: Scene = dataclasses.field(metadata={"section": Scene})
    leader_start: tuple[float, float, float] = required(tuple, item=_POSE_ITEM, size=(3, 3), note="x, y [m], theta [rad]")
    follower_starts: tuple[tuple[float, float, float], ...] = required(
        tuple, item=Bound(tuple, item=_POSE_ITEM, size=(3, 3)), size=(1, MAX_FOLLOWERS), note="one (x, y [m], theta [rad]) per follower")
    formations: dict
    nominal: str
    narrow: str | None
    matrices: dict
    route: tuple[Waypoint, ...] = dataclasses.field(default=())
    zones: tuple[NarrowZone, ...] = ()
    horizon: int = declared(1500, int, 1, 10**9, unit="steps")
    d_min: float = declared(2.0, float, 1e-3, 100.0, unit="m")
    dt: float = declared(T_S, float, 1e-3, 1.0, unit="s")
    leader_speed: float = declared(1.0, float, 1e-3, 100.0, unit="m/s")
    waypoint_threshold: float = declared(1.5, float, 1e-3, 100.0, unit="m")
    lookahead: float = declared(28.0, float, 1e-3, 1e4, unit="m")
    min_leader_speed: float = declared(0.3, float, 1e-3, 100.0, unit="m/s")
    max_rate: float = declared(0.715, float, 1e-3, 100.0, unit="m/s")
    sfr_tolerance: float = declared(0.05, float, 1e-6, 10.0, unit="m")
    leader_turn_radius: float | None = declared(None, float, 1e-3, 1e4, optional=True, unit="m")
    steering_margin: float = declared(1.15, float, 1.0, 10.0)
    extra: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        check_declared(self, "scenario")
        n = len(self.follower_starts)
        if n < 1:
            raise ValueError("a scenario needs at least one follower (follower_starts is empty)")
        forms = {str(k): fm.as_formation(v, f"formations[{k!r}]", n=n) for k, v in dict(self.formations).items()}
        object.__setattr__(self, "formations", forms)
        for key in ("nominal", "narrow"):
            name = getattr(self, key)
            if name is not None and name not in forms:
                raise ValueError(f"{key} formation {name!r} is not among the scenario's formations {sorted(forms)}")
        route = tuple(self.route) if isinstance(self.route, (tuple, list)) else None
        if not route or not all(isinstance(w, Waypoint) for w in route):
            raise ValueError("route must hold at least one waypoint (Waypoint objects)")
        legs = np.hypot(*np.diff(np.array([self.leader_start[:2]] + [(w.x, w.y) for w in route]), axis=0).T)
        if len(route) > MAX_WAYPOINTS or float(legs.sum()) > MAX_ROUTE:
            raise ValueError(f"route must hold at most {MAX_WAYPOINTS} waypoints and be at most {MAX_ROUTE:.0f} m long "
                             f"(from the leader's start), got {len(route)} waypoints over {float(legs.sum()):.0f} m")
        object.__setattr__(self, "route", route)
        zones = tuple(self.zones) if isinstance(self.zones, (tuple, list)) else None
        if zones is None or not all(isinstance(z, NarrowZone) for z in zones):
            raise ValueError("zones must be NarrowZone objects")
        object.__setattr__(self, "zones", zones)
        for name, F in forms.items():
            check_formation(F, name, self.vehicle, self.d_min, self.min_leader_speed)
        mats = {}
        pairs = {(a, b) for a, b in dict(self.matrices)}
        if self.narrow is not None and self.narrow != self.nominal:
            pairs |= {(self.nominal, self.narrow), (self.narrow, self.nominal)}
        for a, b in sorted(pairs):
            if a not in forms or b not in forms:
                raise ValueError(f"matrices key ({a!r}, {b!r}) names an unknown formation; known: {sorted(forms)}")
            given = dict(self.matrices).get((a, b))
            if given is None:
                try:
                    A, cert = fm.design(forms[a], forms[b], self.d_min, self.max_rate)
                except fm.InfeasibleReconfiguration as exc:  # name the formations
                    raise fm.InfeasibleReconfiguration(f"reconfiguration {a!r} -> {b!r}: {exc}", exc.pair, exc.distance) from None
            else:
                A = fm.validate_matrix(given, f"matrices[({a!r}, {b!r})]")
                cert = _certified(A.tobytes(), A.shape[0], forms[a].tobytes(), forms[b].tobytes(), self.d_min)
                if not cert.safe:
                    raise fm.InfeasibleReconfiguration(
                        f"matrices[({a!r}, {b!r})] brings targets {cert.pair} to {cert.min_distance:.2f} m < "
                        f"d_min = {self.d_min} m",
                        cert.pair,
                        cert.min_distance,
                    )
            mats[(a, b)] = A
        object.__setattr__(self, "matrices", mats)

    @property
    def n_followers(self) -> int:
        return len(self.follower_starts)

    def start_poses(self) -> np.ndarray:
        """(N + 1, 3) start poses, leader first."""
        return np.asarray((self.leader_start,) + self.follower_starts, dtype=float)


@functools.lru_cache(maxsize=1024)
def _certified(A: bytes, n: int, F_from: bytes, F_to: bytes, d_min: float) -> fm.Certificate:
    """:func:`fleet_env.formation.certify`, cached: scenarios rebuilt at every reset reuse their matrices."""
    shape = lambda b: np.frombuffer(b, dtype=float).reshape(n, -1)  # noqa: E731
    return fm.certify(shape(A), shape(F_from), shape(F_to), d_min)


def check_formation(F, name: str, vehicle: VehicleParams, d_min: float, min_leader_speed: float) -> None:
    """Raise ValueError if formation ``F`` is infeasible: targets (or a target and the leader, at (0, 0))
    closer than d_min, or lateral offsets so large that the leader bound of eq. (29) falls below
    ``min_leader_speed`` (the verdict is cached: random layouts draw their formations from a few)."""
    F = np.ascontiguousarray(F, dtype=float)
    problem = _formation_problem(F.tobytes(), F.shape, str(name), float(vehicle.v_max), float(vehicle.r_c_min), float(d_min), float(min_leader_speed))
    if problem is not None:
        raise ValueError(problem)


@functools.lru_cache(maxsize=1024)
def _formation_problem(f_bytes: bytes, shape: tuple, name: str, v_max: float, r_c_min: float, d_min: float, min_leader_speed: float) -> str | None:
    F = np.frombuffer(f_bytes, dtype=float).reshape(shape)
    d, pair = fm.min_pair(F)
    if d < d_min:
        return f"formation {name!r} is infeasible: targets {pair} are {d:.2f} m apart < d_T_min = {d_min} m"
    to_leader = np.hypot(F[:, 0], F[:, 1])
    if to_leader.min() < d_min:
        i = int(np.argmin(to_leader))
        return f"formation {name!r} is infeasible: target {i} is {to_leader[i]:.2f} m from the leader < d_T_min"
    lim = fm.leader_limits(F, v_max, r_c_min)
    if lim.v_max < min_leader_speed:
        return (
            f"formation {name!r} is infeasible for the vehicle limits: l_m = {lim.l_m:.2f} m gives a leader bound "
            f"v_L_max = {lim.v_max:.2f} m/s (eq. (29)) < min_leader_speed = {min_leader_speed} m/s"
        )
    return None
