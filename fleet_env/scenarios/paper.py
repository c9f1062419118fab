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
        triangle, line: the two formations (h, l) rows; with other values than the paper's, the
            reconfiguration matrices are designed for them (eq. (31) is certified for the paper's only).
    """

    seeded: ClassVar[bool] = False  # does build() draw from the generator?

    horizon: int = 1400
    leader_speed: float = 1.0
    obstacle_x: float = 45.0
    obstacle_size: tuple[float, float] = (2.0, 2.0)
    n_followers: int = 2
    triangle: tuple = tuple(map(tuple, fm.PAPER_TRIANGLE.tolist()))
    line: tuple = tuple(map(tuple, fm.PAPER_LINE.tolist()))

    def __post_init__(self) -> None:
        if self.n_followers != 2:
            raise ValueError("scenario 'paper' has exactly 2 followers; use scenario='random' to vary N")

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
