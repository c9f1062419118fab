"""The paper's experiment (Sec. VI), as data: 1 leader + 2 followers, triangle <-> line, A of eq. (31).

The paper gives the vehicles, the formations, the matrix and the start offsets but not the route or the
obstacle's position; ours: a 125 m route east with a 2 m box on it at x = 45 m (the triangle cannot pass it,
so the leader asks for the line and back), then a left turn at the leader's minimum radius and 30 m north.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from fleet_env import formation as fm
from fleet_env._validate import Bound, check_declared, declared, documented
from fleet_env.scenarios.base import Scenario, Waypoint
from fleet_env.vehicle import VehicleParams
from fleet_env.world import Box, Scene


#: a formation of the two followers: two (h, l) rows [m] (h <= 0, behind the leader, is checked when it is built)
_FORMATION = Bound(tuple, item=Bound(tuple, item=Bound(float, -50.0, 50.0, unit="m"), size=(2, 2)), size=(2, 2))


@documented
@dataclass(frozen=True)
class PaperSpec:
    """Options of the ``paper`` scenario (override with ``scenario_options``).

    Attributes:
        horizon: episode length [steps] (T_s = 0.1 s).
        leader_speed: the leader's cruise cap [m/s].
        obstacle_x: x of the box on the route [m] (from 10 m: clear of the vehicles' start).
        obstacle_size: (w, h) of the box [m].
        n_followers: 2 (use ``random`` to vary it).
        triangle, line: the two formations, (h, l) rows [m]; with other values than the paper's, the
            reconfiguration matrices are designed for them (eq. (31) is certified for the paper's only).
    """

    seeded: ClassVar[bool] = False  # does build() draw from the generator?

    horizon: int = declared(1400, int, 1, 10**6, unit="steps")
    leader_speed: float = declared(1.0, float, 0.01, 10.0, unit="m/s")
    obstacle_x: float = declared(45.0, float, 10.0, 1e3, unit="m")
    obstacle_size: tuple[float, float] = declared((2.0, 2.0), tuple, item=Bound(float, 0.1, 10.0, unit="m"), size=(2, 2))
    n_followers: int = declared(2, int, 2, 2, note="scenario 'paper' has exactly 2 followers; use scenario='random' to vary N")
    triangle: tuple = declared(tuple(map(tuple, fm.PAPER_TRIANGLE.tolist())), _FORMATION)
    line: tuple = declared(tuple(map(tuple, fm.PAPER_LINE.tolist())), _FORMATION)

    def __post_init__(self) -> None:
        check_declared(self, "scenario_options")

    def build(self, rng=None) -> Scenario:
        tri = fm.as_formation(self.triangle, "scenario_options.triangle", n=2)
        line = fm.as_formation(self.line, "scenario_options.line", n=2)
        paper = np.array_equal(tri, fm.PAPER_TRIANGLE) and np.array_equal(line, fm.PAPER_LINE)
        matrices = {("triangle", "line"): fm.PAPER_A, ("line", "triangle"): fm.PAPER_A} if paper else {}
        route = (
            Waypoint(30.0, 0.0, 0.0, 1.0),
            Waypoint(60.0, 0.0, 0.0, 1.0),
            Waypoint(85.0, 0.0, 0.0, 1.0),
            Waypoint(92.0, 7.0, math.pi / 2, 0.8),
            Waypoint(92.0, 37.0, math.pi / 2, 0.0),
        )
        return Scenario(
            name="paper",
            vehicle=VehicleParams(),
            scene=Scene(obstacles=(Box((self.obstacle_x, 0.0), self.obstacle_size),)),
            leader_start=(0.0, 0.0, 0.0),
            follower_starts=((-6.0, -3.0, 0.0), (-6.0, 3.0, 0.0)),
            formations={"triangle": tri, "line": line},
            nominal="triangle",
            narrow="line",
            matrices=matrices,
            route=route,
            horizon=self.horizon,
            d_min=2.0,
            leader_speed=self.leader_speed,
        )
