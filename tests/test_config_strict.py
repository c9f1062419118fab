"""Strict configuration: every field's type and range is declared once (``fleet_env._validate.Bound`` in the
field's metadata) and enforced from that declaration at construction.

Every value either fails at construction with a ValueError / TypeError naming the field, or works: reset
and 50 steps of random actions give finite observations inside the observation spaces, finite rewards and
a finite state inside ``state_space``. The hypothesis tests walk the declarations themselves (the env
config on the ``paper`` scenario, each scenario's own options on it), so a new field is covered as soon as
it is declared; each case runs under a time bound that fails it on a hang.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import re
import signal

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fleet_env
from fleet_env._validate import Bound, declared_fields
from fleet_env.config import EnvConfig, merge
from fleet_env.scenarios import SCENARIOS, Waypoint, make_spec
from fleet_env.vehicle import ActuatorLimits, VehicleParams

CASE_SECONDS = 30  # a case (construction, reset and 50 steps) past this is a hang; one takes ~0.1 s
STEPS = 50

#: (scenario, override path, bound): the env config's fields on 'paper', then each scenario's options
FIELDS = [("paper", path, bound) for path, bound in declared_fields(EnvConfig)] + [
    (name, f"scenario_options.{path}", bound) for name, spec in SCENARIOS.items() for path, bound in declared_fields(spec)
]
FIELD_IDS = [f"{scenario}:{path}" for scenario, path, _ in FIELDS]
#: declared fields of the objects a user builds a Scenario from (construction only: no env is made of them)
PARTS = [(VehicleParams, path, bound) for path, bound in declared_fields(VehicleParams)] + [
    (Waypoint, path, bound) for path, bound in declared_fields(Waypoint)
]


# ------------------------------------------------------------------ helpers
@contextlib.contextmanager
def time_bound(seconds: float = CASE_SECONDS):
    """Fail the case (TimeoutError) if it runs longer than ``seconds`` (where SIGALRM exists)."""
    if not hasattr(signal, "SIGALRM"):  # pragma: no cover (Windows)
        yield
        return

    def on_alarm(signum, frame):
        raise TimeoutError(f"the case ran past {seconds} s: a hang")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def nested(path: str, value) -> dict:
    """{"a": {"b": value}} for "a.b"."""
    out = value
    for key in reversed(path.split(".")):
        out = {key: out}
    return out


def overrides(path: str, value) -> dict:
    """The ``parallel_env`` keyword arguments that set the field at ``path``."""
    if path.startswith("scenario_options."):
        return {"scenario_options": {path.split(".", 1)[1]: value}}
    return nested(path, value)


def message_name(path: str) -> str:
    """How an error names the field: its section and name ("lidar.n_beams", "scenario_options.horizon")."""
    return ".".join(path.split(".")[-2:])


def accepts(bound: Bound, value) -> bool:
    try:
        bound.check("x", value)
    except ValueError:
        return False
    return True


def assert_runs(env, seed: int) -> None:
    """reset(seed) then 50 steps (or to the episode's end) of seeded random actions: finite observations
    inside their spaces, finite rewards, a finite state inside ``state_space``."""
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    for step in range(STEPS + 1):
        for agent, o in obs.items():
            assert np.isfinite(o).all() and env.observation_space(agent).contains(o), (step, agent, o)
        state = env.state()
        assert np.isfinite(state).all() and env.state_space.contains(state), (step, state)
        if step == STEPS or not env.agents:
            break
        actions = {a: rng.uniform(-1.0, 1.0, 2).astype(np.float32) for a in env.agents}
        obs, rewards, _, _, _ = env.step(actions)
        assert all(math.isfinite(float(r)) for r in rewards.values()), (step, rewards)


def check_case(scenario: str, path: str, bound: Bound, value, seed: int = 0) -> bool:
    """Build the env with the field set to ``value``: a value the declaration rejects must fail at
    construction naming the field; one it accepts either fails naming the field (a cross-field check) or
    runs (:func:`assert_runs`). Returns whether the env was built."""
    with time_bound():
        try:
            env = fleet_env.parallel_env(scenario, **overrides(path, value))
        except (ValueError, TypeError) as exc:
            leaf = path.split(".")[-1]
            expected = message_name(path) if not accepts(bound, value) else leaf
            assert expected in str(exc), f"{path}={value!r}: the error does not name {expected!r}: {exc}"
            return False
        assert accepts(bound, value), f"{path}={value!r} is outside its declaration {bound.describe()!r} but was accepted"
        assert_runs(env, seed)
        return True


# ------------------------------------------------------------------ strategies
def _inside(bound: Bound) -> list:
    """The ends of a number's range (or the nearest floats inside an open end)."""
    out = []
    for end, is_open, toward in ((bound.low, bound.open_low, math.inf), (bound.high, bound.open_high, -math.inf)):
        if end is not None:
            out.append(bound.kind(math.nextafter(end, toward) if is_open else end))
    return out


def valid_values(bound: Bound) -> st.SearchStrategy:
    """Values inside the declaration, its ends included."""
    kind = bound.kind
    if kind is bool:
        s = st.booleans()
    elif kind is str:
        s = st.sampled_from(bound.choices) if bound.choices else st.text(max_size=8)
    elif kind is int:
        s = st.sampled_from(_inside(bound)) | st.integers(bound.low, bound.high)
    elif kind is float:
        s = st.floats(bound.low, bound.high, exclude_min=bound.open_low, exclude_max=bound.open_high, allow_nan=False, allow_infinity=False)
        s = st.sampled_from(_inside(bound)) | s if _inside(bound) else s
    else:
        items = st.lists(valid_values(bound.item), min_size=bound.size[0], max_size=bound.size[1])
        if bound.item.kind in (int, float):  # increasing ones too: (min, max) pairs, preview times
            items = items | st.lists(valid_values(bound.item), min_size=bound.size[0], max_size=bound.size[1], unique=True).map(sorted)
        s = items.map(tuple)
    return s | st.none() if bound.optional else s


#: wrong for every field (a bool or None is right for some: kept only where the declaration rejects them)
ALWAYS_BAD = ["2", "", "nan", float("nan"), float("inf"), -float("inf"), 1e308, -1e308, 2**63, -(2**63), 10**400, {}, {"a": 1}, object()]
SOMETIMES_BAD = [None, True, False, 0, 1, -1, 1.5, 1e-300, -1e-300, [], [1.0], (1, 2), np.float64(1e308)]


def bad_values(bound: Bound) -> st.SearchStrategy:
    """Values outside the declaration: non-numbers, extremes, just outside each end, wrong containers."""
    fixed = ALWAYS_BAD + [v for v in SOMETIMES_BAD if not accepts(bound, v)]
    strategies = [st.sampled_from(fixed)]
    if bound.kind in (int, float):
        ulp = (lambda x, d: x + d) if bound.kind is int else (lambda x, d: math.nextafter(x, d * math.inf))
        edges = []
        if bound.low is not None:
            edges += [bound.low if bound.open_low else ulp(bound.low, -1), bound.low - 1, -abs(bound.low) * 10 - 1]
            strategies.append(st.floats(max_value=bound.low, exclude_max=not bound.open_low, allow_nan=False, allow_infinity=False))
        if bound.high is not None:
            edges += [bound.high if bound.open_high else ulp(bound.high, 1), bound.high + 1, abs(bound.high) * 10 + 1]
            strategies.append(st.floats(min_value=bound.high, exclude_min=not bound.open_high, allow_nan=False, allow_infinity=False))
        if bound.kind is int:
            edges += [float(bound.low if bound.low is not None else 1), np.float64(bound.high or 1), str(bound.low)]
        strategies.append(st.sampled_from(edges))
    elif bound.kind is tuple:
        lo, hi = bound.size
        item = valid_values(bound.item)
        strategies += [
            st.lists(item, min_size=hi + 1, max_size=hi + 3).map(tuple),  # too long
            st.tuples(bad_values(bound.item), st.lists(item, min_size=max(lo - 1, 0), max_size=max(hi - 1, 0))).map(lambda t: (t[0], *t[1])),
            st.just("ab"), st.just({1, 2}), st.just(np.zeros((2, 3, 4))),
        ]
        if lo:
            strategies.append(st.lists(item, max_size=lo - 1).map(tuple))  # too short
    elif bound.kind is str:
        strategies.append(st.text(max_size=8).filter(lambda s: s not in bound.choices))
    return st.one_of(strategies).filter(lambda v: not accepts(bound, v))


def _settings(examples: int):
    return settings(max_examples=examples, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large])


# ------------------------------------------------------------------ (a) the issue's examples
@pytest.mark.parametrize(
    "scenario, path, value",
    [
        ("paper", "control.gains.K_d", "2"),
        ("paper", "observation.lidar.n_beams", True),
        ("paper", "observation.lidar.n_beams", 1e8),
        ("paper", "observation.lidar.n_beams", 10**8),
        ("random", "scenario_options.field_obstacles", 1e6),
        ("random", "scenario_options.field_obstacles", 10**6),
        ("random", "scenario_options.route_obstacles", 1e6),
        ("random", "scenario_options.route_obstacles", 10**6),
        ("paper", "conditions.latency_steps", 1e9),
        ("paper", "conditions.latency_steps", 10**9),
        ("paper", "reward.w_tracking", 1e308),
        ("paper", "reward.w_heading", 1e308),
        ("paper", "reward.w_smoothness", 1e308),
        ("paper", "reward.collision_penalty", 1e308),
        ("paper", "reward.tracking_clip", 1e308),
        ("paper", "observation.lidar.max_range", 1e308),
        ("paper", "observation.lidar.noise_std", 1e308),
        ("paper", "conditions.broadcast_position_std", 1e308),
        ("paper", "conditions.broadcast_heading_std", 1e308),
        ("paper", "conditions.broadcast_speed_std", 1e308),
        ("paper", "conditions.localisation_position_std", 1e308),
        ("paper", "conditions.localisation_heading_std", 1e308),
        ("paper", "max_steps", 2**63),
        ("paper", "control.gains.eps", 1e-300),
    ],
)
def test_the_issues_examples_fail_at_construction_naming_the_field_and_range(scenario, path, value):
    bound = dict((p, b) for s, p, b in FIELDS if s == scenario)[path]
    with pytest.raises(ValueError, match=re.escape(f"{message_name(path)} must be {bound.describe()}, got {value!r}")):
        fleet_env.parallel_env(scenario, **overrides(path, value))


def test_the_message_states_the_range():
    with pytest.raises(ValueError, match=re.escape("lidar.n_beams must be an integer in [1, 1024], got True")):
        fleet_env.parallel_env("paper", observation={"lidar": {"n_beams": True}})
    with pytest.raises(ValueError, match=re.escape("gains.eps must be a number in [1e-6, 10], got 1e-300")):
        fleet_env.parallel_env("paper", control={"gains": {"eps": 1e-300}})
    with pytest.raises(ValueError, match=re.escape("max_steps must be an integer in [1, 1e9] [steps], or None, got 9223372036854775808")):
        fleet_env.parallel_env("paper", max_steps=2**63)
    with pytest.raises(ValueError, match=r"scenario_options.n_followers must be 2 \(scenario 'paper' has exactly 2 followers"):
        fleet_env.parallel_env("paper", scenario_options={"n_followers": 3})


# ------------------------------------------------------------------ the declarations themselves
def test_bound_rules():
    number = Bound(float, 0.0, 10.0, open_low=True, unit="m")
    count = Bound(int, 1, 1024)
    assert number.check("a", 2) == 2.0 and type(number.check("a", 2)) is float
    assert type(number.check("a", np.float32(0.5))) is float and type(count.check("n", np.int64(3))) is int
    for bad in (True, np.bool_(True), "2", None, 0.0, 10.000001, math.nan, math.inf, 10**400, [1.0]):
        with pytest.raises(ValueError, match=re.escape("a must be a number in (0, 10] [m], got")):
            number.check("a", bad)
    for bad in (1e8, 3.0, True, "3", 0, 1025, np.float64(2.0)):
        with pytest.raises(ValueError, match=r"n must be an integer in \[1, 1024\]"):
            count.check("n", bad)
    pairs = Bound(tuple, item=Bound(tuple, item=Bound(float, -1.0, 1.0), size=(2, 2)), size=(1, 3))
    assert pairs.check("p", [[0, 1], np.array([0.5, -1.0])]) == ((0.0, 1.0), (0.5, -1.0))
    assert pairs.check("p", np.zeros((2, 2))) == ((0.0, 0.0), (0.0, 0.0))
    for bad in ([], [[0, 1]] * 4, [[0, 2]], [[0, 1, 2]], "ab", [["0", 1]], np.zeros(())):
        with pytest.raises(ValueError, match="p must be a tuple of 1 to 3 items, each a tuple of 2 items"):
            pairs.check("p", bad)
    assert Bound(int, 1, 9, optional=True).check("h", None) is None
    assert Bound(str, choices=("a", "b")).check("s", "b") == "b"
    with pytest.raises(ValueError, match=r"s must be one of \['a', 'b'\], got 'c'"):
        Bound(str, choices=("a", "b")).check("s", "c")


def test_every_config_field_is_declared_and_its_default_lies_inside():
    classes = {EnvConfig, VehicleParams, ActuatorLimits, Waypoint, *SCENARIOS.values()}
    pending = list(classes)
    while pending:  # the nested sections too
        cls = pending.pop()
        for f in dataclasses.fields(cls):
            if "section" in f.metadata:
                classes.add(f.metadata["section"])
                pending.append(f.metadata["section"])
    hand_checked = {(EnvConfig, "scenario"), (EnvConfig, "scenario_options")}
    for cls in classes:
        defaults = cls(0, 0, 0, 0) if cls is Waypoint else cls()
        for f in dataclasses.fields(cls):
            if (cls, f.name) in hand_checked or "section" in f.metadata:
                continue
            assert "bound" in f.metadata, f"{cls.__name__}.{f.name} has no declared range"
            assert accepts(f.metadata["bound"], getattr(defaults, f.name)), f"{cls.__name__}.{f.name}"
    assert len(FIELDS) > 60


def test_docstrings_list_the_declared_ranges():
    from fleet_env.config import RewardConfig
    from fleet_env.sensors import LidarConfig

    assert "tracking_clip: a number in [0.001, 1000] [m]" in RewardConfig.__doc__
    assert "n_beams: an integer in [1, 1024]" in LidarConfig.__doc__
    assert "observation.lidar.n_beams: an integer in [1, 1024]" in EnvConfig.__doc__
    assert "field_obstacles: an integer in [0, 64]" in SCENARIOS["random"].__doc__


# ------------------------------------------------------------------ (b) every declared field
@pytest.mark.parametrize("scenario, path, bound", FIELDS, ids=FIELD_IDS)
@_settings(40)
@given(data=st.data())
def test_a_value_outside_the_declaration_fails_at_construction_naming_the_field(scenario, path, bound, data):
    value = data.draw(bad_values(bound), label=path)
    assert not check_case(scenario, path, bound, value)


@pytest.mark.parametrize("scenario, path, bound", FIELDS, ids=FIELD_IDS)
@_settings(4)
@given(data=st.data())
def test_a_value_inside_the_declaration_works_or_fails_naming_the_field(scenario, path, bound, data):
    value = data.draw(valid_values(bound), label=path)
    check_case(scenario, path, bound, value, seed=data.draw(st.integers(0, 2), label="seed"))


PART_DEFAULTS = {VehicleParams: VehicleParams(), Waypoint: Waypoint(10.0, 0.0, 0.0, 1.0)}


@pytest.mark.parametrize("cls, path, bound", PARTS, ids=[f"{c.__name__}:{p}" for c, p, _ in PARTS])
@_settings(20)
@given(data=st.data())
def test_vehicle_and_waypoint_values_are_checked_from_their_declarations(cls, path, bound, data):
    value = data.draw(bad_values(bound) | valid_values(bound), label=path)
    base = PART_DEFAULTS[cls]
    with time_bound():
        try:
            built = merge(base, nested(path, value))
        except ValueError as exc:
            assert (message_name(path) if not accepts(bound, value) else path.split(".")[-1]) in str(exc), exc
            return
    assert accepts(bound, value)
    stored = built
    for key in path.split("."):
        stored = getattr(stored, key)
    assert stored == bound.check("x", value)


def test_scenario_fields_are_checked_from_their_declarations():
    paper = make_spec("paper").build(None)
    for name, bad in (("horizon", 2**63), ("horizon", 1.5), ("dt", "0.1"), ("d_min", True), ("leader_turn_radius", math.inf), ("sfr_tolerance", 0.0)):
        with pytest.raises(ValueError, match=f"scenario.{name} must be"):
            dataclasses.replace(paper, **{name: bad})
    assert dataclasses.replace(paper, leader_turn_radius=8, horizon=np.int64(20)).leader_turn_radius == 8.0


FORMATION = st.lists(st.tuples(st.floats(-20.0, -1.0), st.floats(-8.0, 8.0)), min_size=2, max_size=2).map(tuple)


@pytest.mark.parametrize("which", ["triangle", "line"])
@_settings(6)
@given(formation=FORMATION)
def test_formations_near_the_papers_work_or_fail_naming_the_formation(which, formation):
    """The generic draws of (h, l) rows in [-50, 50] m are almost all infeasible (targets too close, too
    wide for the leader, or ahead of it); these lie where feasible ones are common."""
    path = f"scenario_options.{which}"
    check_case("paper", path, dict((p, b) for s, p, b in FIELDS if s == "paper")[path], formation)
