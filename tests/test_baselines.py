"""Baseline policies: the common interface, valid actions, seeding, and how they compare on `paper`."""

import numpy as np
import pytest

import fleet_env
from baselines import POLICIES, make_policy
from fleet_env.metrics import EpisodeRecorder


def _run(name, steps=400, seed=0):
    env = fleet_env.parallel_env("paper", max_steps=steps, termination={"end_on_collision": False})
    policy = make_policy(name, env)
    obs, infos = env.reset(seed=seed)
    policy.reset(seed=seed)
    rec = EpisodeRecorder(env)
    rec.reset(infos)
    space = env.action_space("follower_0")
    while env.agents:
        actions = policy.act(obs, infos)
        assert sorted(actions) == sorted(env.agents)
        assert all(space.contains(a) for a in actions.values())
        obs, rewards, *_, infos = env.step(actions)
        rec.record(infos, rewards)
    return rec.summary()["fleet"]


@pytest.mark.parametrize("name", POLICIES)
def test_every_policy_drives_the_env(name):
    fleet = _run(name, steps=60)
    assert fleet["steps"] == 60


@pytest.mark.slow
def test_trackers_beat_the_zero_action_and_the_expert_beats_them():
    """Whole `paper` episode (seed 0), measured: mean tracking error expert 0.19 m, pure pursuit 0.27 m,
    proportional 1.15 m, zero action 26 m. (Over the first 40 s alone pure pursuit is ahead: the expert's
    law lags more while the first reconfiguration moves the targets sideways.)"""
    err = {name: _run(name, steps=1400)["mean_tracking_error"] for name in ("expert", "pure-pursuit", "proportional", "zero")}
    assert err["expert"] < err["pure-pursuit"] < err["zero"]
    assert err["proportional"] < err["zero"]


def test_random_policy_is_seeded():
    env = fleet_env.parallel_env("paper")
    obs, _ = env.reset(seed=0)
    a, b = make_policy("random", env), make_policy("random", env)
    a.reset(seed=5)
    b.reset(seed=5)
    for _ in range(3):
        x, y = a.act(obs), b.act(obs)
        for k in x:
            np.testing.assert_array_equal(x[k], y[k])


def test_unknown_policy():
    with pytest.raises(ValueError, match="unknown policy 'pid'; valid policies"):
        make_policy("pid", fleet_env.parallel_env("paper"))


def test_a_learned_family_before_import_training_says_to_import_it(monkeypatch):
    from baselines import registry

    monkeypatch.setattr(registry, "_PREFIXES", {})  # as before `import training`
    with pytest.raises(ValueError, match="`import training` registers the bc:, ppo: and rllib: loaders"):
        make_policy("bc:models/bc", fleet_env.parallel_env("paper"))
