"""Typed configuration: frozen dataclasses, merged recursively from plain dicts, unknown keys rejected.

``merge(cfg, {"reward": {"w_tracking": 2.0}})`` returns a new ``cfg`` with only that field changed;
``merge(cfg, {"reward": {"w_trackin": 2.0}})`` raises ``ValueError: unknown config key 'reward.w_trackin';
valid keys: ...``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from fleet_env._validate import Bound, check_declared, declared, documented, section
from fleet_env.actions import ActionConfig
from fleet_env.conditions import ConditionsConfig
from fleet_env.control.limit_cycle import LimitCycleConfig
from fleet_env.control.lyapunov import LyapunovGains
from fleet_env.sensors import LidarConfig


def merge(cfg, overrides: dict[str, Any] | None, path: str = ""):
    """Recursive override of a frozen dataclass ``cfg`` by a dict (nested dataclasses take dicts)."""
    if not overrides:
        return cfg
    if not isinstance(overrides, dict):
        raise ValueError(f"config {path or 'overrides'} must be a dict, got {type(overrides).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cfg)}
    changes = {}
    for key, value in overrides.items():
        name = f"{path}.{key}" if path else str(key)
        if key not in fields:
            raise ValueError(f"unknown config key {name!r}; valid keys: {sorted(fields)}")
        current = getattr(cfg, key)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            changes[key] = merge(current, value, name)
        elif dataclasses.is_dataclass(current) and not isinstance(value, type(current)):
            raise ValueError(f"config section {name!r} must be a dict of its fields (or a {type(current).__name__}), "
                             f"got {type(value).__name__} {value!r}")
        else:
            changes[key] = value
    try:
        return dataclasses.replace(cfg, **changes)
    except (TypeError, ValueError) as exc:
        message = str(exc)
        if path and path.split("[")[0] in message:  # the field's own check already names it
            raise ValueError(message) from None
        raise ValueError(f"bad value in config {path or 'overrides'}: {message}") from None


def env_config(scenario, overrides: dict, caller: str = "parallel_env") -> "EnvConfig":
    """The :class:`EnvConfig` of ``scenario`` with the keyword arguments ``overrides`` of ``caller`` merged
    in. ``max_cycles`` (PettingZoo's name) is an alias of ``max_steps``. An unknown keyword raises
    TypeError, as Python does for a function (clients such as TorchRL rely on it); unknown keys inside a
    section raise ValueError naming the section."""
    overrides = dict(overrides)
    if "max_cycles" in overrides:
        cycles = overrides.pop("max_cycles")
        if "max_steps" in overrides and overrides["max_steps"] != cycles:
            raise ValueError(f"max_cycles={cycles!r} and max_steps={overrides['max_steps']!r} disagree (max_cycles is an alias of max_steps)")
        overrides["max_steps"] = cycles
    fields = [f.name for f in dataclasses.fields(EnvConfig) if f.name != "scenario"]
    for key in overrides:
        if key not in fields:
            raise TypeError(f"{caller}() got an unexpected keyword argument {key!r}; valid keyword arguments: "
                            f"{['scenario', 'render_mode', 'max_cycles'] + sorted(fields)}")
    return merge(EnvConfig(scenario=scenario), overrides)


@documented
@dataclass(frozen=True)
class RewardConfig:
    """Per-follower reward (env v4), each term reported in ``infos[agent]["reward_<term>"]``.

    With d the distance to the target, the proximity p = 1 - min(d, tracking_clip) / tracking_clip in
    [0, 1], and (dv_w, dgamma_w) the most the actuators change a command in one step
    (:func:`fleet_env.actions.window`)::

        tracking   = w_tracking * p
        precision  = w_precision * exp(-d / precision_scale)
        heading    = w_heading * p * (1 + cos e_theta) / 2
        smoothness = w_smoothness * p * (1 - ((dv / dv_w)^2 + (dgamma / dgamma_w)^2) / 2)
        collision  = -collision_penalty on a step with a contact of this follower, else 0

    Why two tracking terms: a reward has to rank followers by how well they follow at every distance. The
    linear term's slope is w_tracking / tracking_clip = 0.1 per metre out to 10 m, so a follower 5 m off
    still has a gradient back, but 0.3 m and 0.03 m differ by only 0.027 a step (the v3 reward, with this
    term alone at 5 m, gave the expert 1.294 a step and a PPO policy at 14x its error 1.207: PPO settled
    where the gradient vanished). The precision term's slope is w_precision / precision_scale = 6.7 per
    metre at d = 0 and falls off by e every 0.15 m: 0.82 at 0.03 m, 0.14 at 0.3 m, 0.001 at 1 m, so a step
    at 0.03 m earns ~0.7 more than one at 0.3 m. Together the reward is strictly decreasing in d out to
    tracking_clip, steep where a good follower lives and sloped where a lost one is.
    (``benchmarks/reward_ranking.py`` prints the per-step reward of the expert, of followers at 10x and 100x
    its error and of random actions.) Smoothness is measured against the actuator window, where the
    v3 reward's (dv / v_max)^2 + (dgamma / gamma_max)^2 could not exceed 0.05 under the limits.

    Every step without a contact earns >= 0 (at most w_tracking + w_precision + w_heading + w_smoothness =
    2.3 with the defaults), so ending an episode early never pays; a collision step earns < 0 whenever
    collision_penalty > that sum (10 > 2.3). The weights are unitless reward per step; ``tracking_clip`` and
    ``precision_scale`` are distances [m].
    """

    w_tracking: float = declared(1.0, float, 0.0, 100.0)
    tracking_clip: float = declared(10.0, float, 1e-3, 1e3, unit="m")
    w_precision: float = declared(1.0, float, 0.0, 100.0)
    precision_scale: float = declared(0.15, float, 1e-3, 1e3, unit="m")
    w_heading: float = declared(0.2, float, 0.0, 100.0)
    w_smoothness: float = declared(0.1, float, 0.0, 100.0)
    collision_penalty: float = declared(10.0, float, 0.0, 1e4)

    def __post_init__(self) -> None:
        check_declared(self, "reward")


@documented
@dataclass(frozen=True)
class ObservationConfig:
    """What a follower observes (see the env docstring's table).

    Attributes:
        lidar: the range sensor.
        k_nearest: how many nearest other vehicles (leader included) are observed (default 6: every other
            vehicle of the largest fleet, so the lidar expert can tell every vehicle from an obstacle).
        max_error: bound on |e_x|, |e_y| [m] (values are clipped to it).
        max_vehicle_distance: bound on the observed relative positions [m]; missing neighbours read as
            (max_vehicle_distance, 0) with zero velocity.
        preview_times: the target's path ahead is observed at these times [s] ahead (increasing; () for
            none): where the target will be, from the leader's recorded path (``Leader.preview``).
        max_broadcast_age: bound on the observed broadcast age [s] (values are clipped to it).
    """

    lidar: LidarConfig = section(LidarConfig, lambda: LidarConfig(n_beams=16, max_range=10.0))
    k_nearest: int = declared(6, int, 0, 32)
    max_error: float = declared(20.0, float, 1e-3, 1e3, unit="m")
    max_vehicle_distance: float = declared(20.0, float, 1e-3, 1e3, unit="m")
    preview_times: tuple[float, ...] = declared((1.5, 3.0, 4.5, 6.0), tuple, item=Bound(float, 0.0, 60.0, open_low=True, unit="s"),
                                                size=(0, 16), note="increasing")
    max_broadcast_age: float = declared(10.0, float, 1e-3, 1e4, unit="s")

    def __post_init__(self) -> None:
        check_declared(self, "observation")
        times = self.preview_times
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ValueError(f"observation.preview_times must be increasing times [s], got {times!r}")


@documented
@dataclass(frozen=True)
class TerminationConfig:
    """Episode end: with ``end_on_collision`` a contact ends the episode for the whole fleet on that step
    (the followers in the contact terminated, the others truncated); otherwise colliders are held and the
    episode goes on."""

    end_on_collision: bool = declared(True, bool)

    def __post_init__(self) -> None:
        check_declared(self, "termination")


@documented
@dataclass(frozen=True)
class ExpertConfig:
    """Controllers of the leader and of the expert followers."""

    gains: LyapunovGains = section(LyapunovGains)
    limit_cycle: LimitCycleConfig = section(LimitCycleConfig)

    def __post_init__(self) -> None:
        check_declared(self, "control")


@documented
@dataclass(frozen=True)
class RenderConfig:
    """Rendering only: frame ``width`` and ``height`` [px], scale ``pixels_per_meter`` [px/m] (None: zoom to
    fit the fleet and its targets), whether to draw the followers' lidar rays (``lidar``)."""

    width: int = declared(640, int, 16, 8192, unit="px")
    height: int = declared(480, int, 16, 8192, unit="px")
    pixels_per_meter: float | None = declared(None, float, 1e-3, 1e3, optional=True, unit="px/m")
    lidar: bool = declared(False, bool)

    def __post_init__(self) -> None:
        check_declared(self, "render")


@documented
@dataclass(frozen=True)
class EnvConfig:
    """Everything an environment is built from. ``scenario`` names a registered scenario (its own fields
    are overridden through ``scenario_options``, validated by the scenario's spec), or is a built
    :class:`fleet_env.scenarios.Scenario` or a spec object with ``n_followers`` and ``build(rng)``.
    ``max_steps``: the episode's length [steps]; None: the scenario's horizon."""

    scenario: Any = "paper"
    scenario_options: dict = field(default_factory=dict)
    max_steps: int | None = declared(None, int, 1, 10**9, optional=True, unit="steps")
    action: ActionConfig = section(ActionConfig)
    reward: RewardConfig = section(RewardConfig)
    observation: ObservationConfig = section(ObservationConfig)
    termination: TerminationConfig = section(TerminationConfig)
    control: ExpertConfig = section(ExpertConfig)
    conditions: ConditionsConfig = section(ConditionsConfig)
    render: RenderConfig = section(RenderConfig)

    def __post_init__(self) -> None:
        check_declared(self, "")
        if not isinstance(self.scenario_options, dict):
            raise ValueError("scenario_options must be a dict")
