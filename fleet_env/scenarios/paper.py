"""The paper's experiment (Sec. VI), as data: 1 leader + 2 followers, triangle <-> line, A of eq. (31).

The paper gives the vehicles, the formations, the matrix and the start offsets but not the route or the
obstacle's position; ours: a 125 m route east with a 2 m box on it at x = 45 m (the triangle cannot pass it,
so the leader asks for the line and back), then a left turn at the leader's minimum radius and 30 m north.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from fleet_env import formation as fm
from fleet_env.scenarios.base import Scenario, Waypoint
from fleet_env.vehicle import VehicleParams
from fleet_env.world import Box, Scene


@dataclass(frozen=True)
class PaperSpec:
    """Options of the ``paper`` scenario (override with ``scenario_options``).

    Attributes:
        horizon: episode length [steps] (T_s = 0.1 s).
        leader_speed: the leader's cruise cap [m/s].
        obstacle_x: x of the box on the route [m].
        obstacle_size: (w, h) of the box [m].
    """

    seeded: ClassVar[bool] = False  # does build() draw from the generator?

    horizon: int = 1400
    leader_speed: float = 1.0
    obstacle_x: float = 45.0
    obstacle_size: tuple[float, float] = (2.0, 2.0)
    n_followers: int = 2

    def __post_init__(self) -> None:
        if self.n_followers != 2:
            raise ValueError("scenario 'paper' has exactly 2 followers; use scenario='random' to vary N")

    def build(self, rng=None) -> Scenario:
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
            formations={"triangle": fm.PAPER_TRIANGLE, "line": fm.PAPER_LINE},
            nominal="triangle",
            narrow="line",
            matrices={("triangle", "line"): fm.PAPER_A, ("line", "triangle"): fm.PAPER_A},
            route=route,
            horizon=self.horizon,
            d_min=2.0,
            leader_speed=self.leader_speed,
        )
