"""Fixed courses for the benchmark suite: ``corridor`` (forces a line), ``slalom`` (several obstacles) and
``curves`` (tight turns near the leader's limits). Two followers in the paper's formations and matrix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from fleet_env import formation as fm
from fleet_env._validate import check_declared, declared, documented
from fleet_env.scenarios.base import NarrowZone, Scenario, Waypoint
from fleet_env.vehicle import VehicleParams
from fleet_env.world import Box, Circle, Scene, Segment


def _paper_like(name, scene, route, horizon, zones=()) -> Scenario:
    return Scenario(
        name=name,
        vehicle=VehicleParams(),
        scene=scene,
        leader_start=(0.0, 0.0, 0.0),
        follower_starts=((-6.0, -3.0, 0.0), (-6.0, 3.0, 0.0)),
        formations={"triangle": fm.PAPER_TRIANGLE, "line": fm.PAPER_LINE},
        nominal="triangle",
        narrow="line",
        matrices={("triangle", "line"): fm.PAPER_A, ("line", "triangle"): fm.PAPER_A},
        route=route,
        zones=tuple(zones),
        horizon=horizon,
    )


@documented
@dataclass(frozen=True)
class CorridorSpec:
    """A 30 m corridor 7 m wide (road boundaries) on a straight 130 m route: the triangle (6 m wide plus
    the footprints) does not fit, so the leader plans the line for it."""

    seeded: ClassVar[bool] = False
    horizon: int = declared(1500, int, 1, 10**6, unit="steps")
    n_followers: int = declared(2, int, 2, 2, note="scenario 'corridor' has exactly 2 followers")

    def __post_init__(self) -> None:
        check_declared(self, "scenario_options")

    def build(self, rng=None) -> Scenario:
        x0, x1, half = 50.0, 80.0, 3.5
        walls = (Segment((x0, half), (x1, half), 0.1), Segment((x0, -half), (x1, -half), 0.1))
        route = (Waypoint(65.0, 0.0, 0.0, 1.0), Waypoint(130.0, 0.0, 0.0, 0.0))
        return _paper_like("corridor", Scene(boundaries=walls), route, self.horizon, [NarrowZone(x0, x1, "corridor")])


@documented
@dataclass(frozen=True)
class SlalomSpec:
    """Four obstacles alternating a metre either side of a straight 150 m route: the formation narrows to a
    line and stays so between them (too close to restore the triangle in between)."""

    seeded: ClassVar[bool] = False
    horizon: int = declared(1800, int, 1, 10**6, unit="steps")
    n_followers: int = declared(2, int, 2, 2, note="scenario 'slalom' has exactly 2 followers")

    def __post_init__(self) -> None:
        check_declared(self, "scenario_options")

    def build(self, rng=None) -> Scenario:
        obstacles = (
            Box((45.0, 1.0), (1.5, 1.5), 0.3),
            Circle((62.0, -1.0), 0.8),
            Box((79.0, 1.0), (1.5, 1.5), -0.2),
            Circle((96.0, -1.0), 0.8),
        )
        route = (Waypoint(75.0, 0.0, 0.0, 1.0), Waypoint(150.0, 0.0, 0.0, 0.0))
        return _paper_like("slalom", Scene(obstacles=obstacles), route, self.horizon)


@documented
@dataclass(frozen=True)
class CurvesSpec:
    """An S of four quarter turns of radius 7 m (the triangle's leader bound is 5.83 m), no obstacles."""

    seeded: ClassVar[bool] = False
    horizon: int = declared(1500, int, 1, 10**6, unit="steps")
    n_followers: int = declared(2, int, 2, 2, note="scenario 'curves' has exactly 2 followers")

    def __post_init__(self) -> None:
        check_declared(self, "scenario_options")

    def build(self, rng=None) -> Scenario:
        r = 7.0
        route = (
            Waypoint(20.0, 0.0, 0.0, 1.0),
            Waypoint(20.0 + r, r, math.pi / 2, 0.8),
            Waypoint(20.0 + r, r + 15.0, math.pi / 2, 1.0),
            Waypoint(20.0, 2 * r + 15.0, math.pi, 0.8),
            Waypoint(5.0, 2 * r + 15.0, math.pi, 1.0),
            Waypoint(5.0 - r, 3 * r + 15.0, math.pi / 2, 0.8),
            Waypoint(5.0 - r, 3 * r + 35.0, math.pi / 2, 0.0),
        )
        return _paper_like("curves", Scene(), route, self.horizon)
