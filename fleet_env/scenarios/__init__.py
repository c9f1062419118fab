"""Scenarios by name: ``paper`` (the article's experiment), ``random`` (seeded procedural layouts) and the
fixed courses ``corridor``, ``slalom``, ``curves`` of the benchmark suite.

A scenario spec is a frozen dataclass of options; ``make_spec(name, options)`` merges ``options`` into it
(unknown keys are rejected with the valid ones listed) and ``spec.build(rng)`` lays out one episode.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from fleet_env.config import merge
from fleet_env.scenarios.base import NarrowZone, Scenario, Waypoint, check_formation
from fleet_env.scenarios.courses import CorridorSpec, CurvesSpec, SlalomSpec
from fleet_env.scenarios.paper import PaperSpec
from fleet_env.scenarios.random import RandomSpec

SCENARIOS = {"paper": PaperSpec, "random": RandomSpec, "corridor": CorridorSpec, "slalom": SlalomSpec, "curves": CurvesSpec}


@dataclass(frozen=True, eq=False)
class FixedScenario:
    """The spec of a user-built :class:`Scenario`: every reset plays it as it is."""

    scenario: Scenario
    seeded: ClassVar[bool] = False

    @property
    def n_followers(self) -> int:
        return self.scenario.n_followers

    def build(self, rng=None) -> Scenario:
        return self.scenario


def make_spec(name, options: dict | None = None):
    """The spec of scenario ``name`` with ``options`` merged in. ``name`` may also be a built
    :class:`Scenario` (for example ``dataclasses.replace`` of one with another ``Scene``), played as it is,
    or any spec object with ``n_followers`` and ``build(rng) -> Scenario`` (``seeded``: whether ``build``
    draws from the generator, True when absent); ``options`` then must be empty."""
    if not isinstance(name, str):
        if options:
            raise ValueError("scenario_options apply to a scenario given by name, not to a Scenario or spec object")
        if isinstance(name, Scenario):
            return FixedScenario(name)
        if callable(getattr(name, "build", None)) and isinstance(getattr(name, "n_followers", None), int):
            return name
        raise ValueError(f"scenario must be a name {sorted(SCENARIOS)}, a Scenario or a spec with n_followers and "
                         f"build(rng), got {type(name).__name__}")
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; valid scenarios: {sorted(SCENARIOS)}")
    return merge(SCENARIOS[name](), options or {}, path=f"scenario_options[{name}]")


__all__ = ["SCENARIOS", "FixedScenario", "NarrowZone", "PaperSpec", "RandomSpec", "Scenario", "Waypoint", "check_formation", "make_spec"]
