"""User-built scenarios: a Scenario instance or any spec with build(rng), wherever a name is accepted."""

import dataclasses

import gymnasium
import numpy as np
import pytest

import fleet_env
from baselines.expert import ExpertPolicy
from fleet_env import benchmark as bm
from fleet_env.scenarios import Waypoint, make_spec
from fleet_env.world import Circle, Scene


def _custom():
    """The paper's vehicles and formations on another scene and route: two posts beside a straight road."""
    base = make_spec("paper").build(None)
    scene = Scene(obstacles=(Circle((40.0, 9.0), 1.0), Circle((60.0, -9.0), 1.0)))
    route = (Waypoint(40.0, 0.0, 0.0, 1.0), Waypoint(80.0, 0.0, 0.0, 0.0))
    return dataclasses.replace(base, name="posts", scene=scene, route=route, narrow=None, zones=(), horizon=300)


def _run(env, seed=0):
    expert = ExpertPolicy(env)
    obs, infos = env.reset(seed=seed)
    poses = []
    while env.agents:
        obs, rewards, terms, truncs, infos = env.step(expert.act(obs, infos))
        poses.append(env.world.pose.copy())
    return np.array(poses), terms


def test_a_built_scenario_is_played_as_it_is():
    sc = _custom()
    env = fleet_env.parallel_env(sc)
    assert env.scenario is sc and env.n_followers == 2 and not env.seeded_layout
    poses, terms = _run(env)
    assert len(poses) == 300 and not any(terms.values())  # the expert drives it without a contact
    assert poses[-1, 0, 0] > 25.0  # the leader went down the new route
    again, _ = _run(fleet_env.parallel_env(sc), seed=5)
    np.testing.assert_array_equal(poses, again)  # a fixed layout: the seed does not change it


class TwoPostSpec:
    """A spec of one's own: the posts' x drawn from the generator at every reset."""

    n_followers = 2
    seeded = True

    def build(self, rng):
        x = float(rng.uniform(30.0, 60.0))
        return dataclasses.replace(_custom(), scene=Scene(obstacles=(Circle((x, 9.0), 1.0),)))


def test_a_spec_with_build_draws_from_the_reset_generator():
    env = fleet_env.parallel_env(TwoPostSpec())
    env.reset(seed=1)
    a = env.scenario.scene.obstacles[0].center[0]
    env.reset(seed=2)
    b = env.scenario.scene.obstacles[0].center[0]
    env.reset(seed=1)
    assert env.scenario.scene.obstacles[0].center[0] == a != b


def test_built_scenarios_in_the_aec_gymnasium_and_benchmark_apis():
    sc = _custom()
    aec = fleet_env.env(sc)
    aec.reset(seed=0)
    assert aec.agents == ["follower_0", "follower_1"]
    g = gymnasium.make("fleet_env/Follower-v4", scenario=sc)
    obs, _ = g.reset(seed=0)
    assert obs.shape == g.observation_space.shape
    bm.SUITES["custom-test"] = ([bm.Cell("posts", sc, max_steps=50)], ["ideal"])
    try:
        result = bm.benchmark(["expert"], "custom-test", episodes=1, workers=1, progress=False)
    finally:
        del bm.SUITES["custom-test"]
    assert result["table"][0]["scenario"] == "posts" and result["table"][0]["collision_free"] == 1.0


def test_bad_scenario_objects_are_rejected_clearly():
    with pytest.raises(ValueError, match="scenario_options apply to a scenario given by name"):
        fleet_env.parallel_env(_custom(), scenario_options={"horizon": 5})
    with pytest.raises(ValueError, match="scenario must be a name"):
        fleet_env.parallel_env(42)
