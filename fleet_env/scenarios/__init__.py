"""Scenarios by name: ``paper`` (the article's experiment), ``random`` (seeded procedural layouts) and the
fixed courses ``corridor``, ``slalom``, ``curves`` of the benchmark suite.

A scenario spec is a frozen dataclass of options; ``make_spec(name, options)`` merges ``options`` into it
(unknown keys are rejected with the valid ones listed) and ``spec.build(rng)`` lays out one episode.
"""

from __future__ import annotations

from fleet_env.config import merge
from fleet_env.scenarios.base import NarrowZone, Scenario, Waypoint, check_formation
from fleet_env.scenarios.courses import CorridorSpec, CurvesSpec, SlalomSpec
from fleet_env.scenarios.paper import PaperSpec
from fleet_env.scenarios.random import RandomSpec

SCENARIOS = {"paper": PaperSpec, "random": RandomSpec, "corridor": CorridorSpec, "slalom": SlalomSpec, "curves": CurvesSpec}


def make_spec(name: str, options: dict | None = None):
    """The spec of scenario ``name`` with ``options`` merged in."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; valid scenarios: {sorted(SCENARIOS)}")
    return merge(SCENARIOS[name](), options or {}, path=f"scenario_options[{name}]")


__all__ = ["SCENARIOS", "NarrowZone", "PaperSpec", "RandomSpec", "Scenario", "Waypoint", "check_formation", "make_spec"]
