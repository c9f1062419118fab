"""The benchmark's suites: scenario cells x conditions (data only; :mod:`fleet_env.benchmark` runs them and
:mod:`training.mixture` trains on the standard one's scenarios).

``standard`` = {paper, random with 2 / 4 / 6 followers, corridor, slalom, curves} x {ideal, latency 0.3 s,
20 % packet loss, localisation noise 0.1 m}; ``stress`` (the expert's own test, ideal link) = random layouts
with boxes on the followers' own lanes (with and without a narrow formation), a dense obstacle field (60
draws, 1 m from the outer lanes), every waypoint a turn at the leader's radius bound, and 6 followers with
lane boxes; ``tiny`` = paper and random N = 2, ideal, 60 steps: a smoke test of the benchmark's machinery
(too short to compare policies).
"""

from __future__ import annotations

from dataclasses import dataclass, field

CONDITIONS = {
    "ideal": {},
    "latency 0.3 s": {"latency_steps": 3},
    "packet loss 20 %": {"packet_loss": 0.2},
    "localisation 0.1 m": {"localisation_position_std": 0.1},
}



@dataclass(frozen=True)
class Cell:
    """One scenario of a suite: a scenario name, its options and a label."""

    label: str
    scenario: str
    options: dict = field(default_factory=dict)
    max_steps: int | None = None


#: every waypoint turns (by up to 60 deg, the layouts' certified bound) after short legs
_TURNS = {"n_waypoints": (5, 7), "straight_probability": 0.0, "leg_lengths": (25.0, 30.0)}
#: boxes on the followers' lanes instead of the leader's route, formations with lanes beside the leader's
_LANES = {"lane_obstacles": 2, "route_obstacles": 0, "n_waypoints": (3, 5), "shapes": ("triangle", "echelon", "diamond")}

SUITES = {
    "standard": (
        [
            Cell("paper", "paper"),
            Cell("random N=2", "random", {"n_followers": 2}),
            Cell("random N=4", "random", {"n_followers": 4}),
            Cell("random N=6", "random", {"n_followers": 6}),
            Cell("corridor", "corridor"),
            Cell("slalom", "slalom"),
            Cell("curves", "curves"),
        ],
        list(CONDITIONS),
    ),
    "stress": (
        [
            Cell("lane boxes", "random", _LANES | {"n_followers": 3}),
            Cell("lane boxes, no narrow", "random", _LANES | {"n_followers": 3, "narrow": False}),
            Cell("dense field", "random", {"n_followers": 4, "field_obstacles": 60, "field_clearance": 1.0}),
            Cell("tight turns", "random", _TURNS | {"n_followers": 4}),
            Cell("N=6 lane boxes", "random", _LANES | {"n_followers": 6}),
        ],
        ["ideal"],
    ),
    "counts": (
        [Cell(f"random N={n}", "random", {"n_followers": n}) for n in (1, 3, 5)],
        list(CONDITIONS),
    ),
    "tiny": ([Cell("paper", "paper", max_steps=60), Cell("random N=2", "random", {"n_followers": 2}, max_steps=60)], ["ideal"]),
}


