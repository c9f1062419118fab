"""gymnasium.make_vec("fleet_env/Follower-v4", vectorization_mode="vector_entry_point"): a real Gymnasium
VectorEnv on the batched engine, next-step auto-reset, Gymnasium's vector wrappers on it, and copy k
playing exactly what Follower-v4 plays from seed + k, across episode ends."""

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from gymnasium.wrappers.vector import NormalizeObservation, RecordEpisodeStatistics

import fleet_env


def _make(num_envs, **kwargs):
    return gymnasium.make_vec("fleet_env/Follower-v4", num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)


def test_make_vec_gives_a_batched_gymnasium_vector_env():
    env = _make(4, max_steps=20)
    single = gymnasium.make("fleet_env/Follower-v4")
    assert isinstance(env, VectorEnv) and env.num_envs == 4
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert env.observation_space == batch_space(single.observation_space, 4)
    assert env.action_space == batch_space(single.action_space, 4)
    obs, infos = env.reset(seed=0)
    assert obs.shape == (4,) + single.observation_space.shape and infos["expert_action"].shape == (4, 2)
    assert isinstance(fleet_env.vector_env(2).metadata["autoreset_mode"], AutoresetMode)


def test_gymnasium_vector_wrappers_work_on_it():
    env = NormalizeObservation(RecordEpisodeStatistics(_make(3, max_steps=25)))
    obs, infos = env.reset(seed=0)
    ended = []
    for _ in range(60):
        obs, rewards, terminations, truncations, infos = env.step(infos["expert_action"])
        assert np.isfinite(obs).all() and rewards.shape == (3,)
        if "episode" in infos:
            ended.append(infos["episode"]["l"][infos["_episode"]].tolist())
    # each copy's episodes last 25 steps; the step after an end is the next episode's reset (next-step mode)
    assert ended == [[25, 25, 25], [25, 25, 25]]
    assert abs(float(np.mean(obs))) < 5.0  # normalised


@pytest.mark.parametrize("scenario, kwargs", [("paper", {}), ("random", {"scenario_options": {"n_followers": 2}, "conditions": {"packet_loss": 0.3}})])
def test_copy_k_plays_what_follower_v2_plays_from_seed_plus_k(scenario, kwargs):
    steps, K = 65, 3
    venv = _make(K, scenario=scenario, max_steps=30, **kwargs)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, K, 2)).astype(np.float32)
    obs, infos = venv.reset(seed=10)
    got = [(obs, np.zeros(K), np.zeros(K, bool))]
    for t in range(steps):
        obs, rewards, terminations, truncations, infos = venv.step(actions[t])
        got.append((obs, rewards, terminations | truncations))
    for k in range(K):
        env = gymnasium.make("fleet_env/Follower-v4", scenario=scenario, max_steps=30, **kwargs)
        o, _ = env.reset(seed=10 + k)
        mine, t, done = [(o, 0.0, False)], 0, False
        while t < steps:
            if done:  # the vector env's step after an end is the new episode's first observation
                o, _ = env.reset()
                mine.append((o, 0.0, False))
                done = False
            else:
                o, r, term, trunc, _ = env.step(actions[t, k])
                done = term or trunc
                mine.append((o, r, done))
            t += 1
        for (vo, vr, vd), (so, sr, sd) in zip(got, mine):
            np.testing.assert_allclose(vo[k], so, atol=1e-9)
            assert vr[k] == pytest.approx(sr, abs=1e-9) and vd[k] == sd
        assert sum(d for _, _, d in mine) == 2  # two episode ends on the way


def test_the_spec_carries_the_horizon_and_time_limit_applies_alike():
    """Follower-v4's spec has max_episode_steps (paper's horizon): make() wraps it in Gymnasium's TimeLimit,
    and make_vec truncates its copies the same way."""
    paper = fleet_env.parallel_env("paper")
    paper.reset(seed=0)
    assert gymnasium.spec("fleet_env/Follower-v4").max_episode_steps == fleet_env.FOLLOWER_HORIZON == paper.max_steps
    kwargs = {"scenario": "random", "scenario_options": {"n_followers": 2}, "max_episode_steps": 12}
    env = gymnasium.make("fleet_env/Follower-v4", **kwargs)
    env.reset(seed=4)
    assert env.unwrapped.par.max_steps > 12 and [env.step(np.zeros(2, np.float32))[3] for _ in range(12)] == [False] * 11 + [True]
    venv = _make(2, **kwargs)
    actions = np.zeros((30, 2, 2), np.float32)
    obs, _ = venv.reset(seed=4)
    ends = []
    for t in range(30):
        obs, _, term, trunc, _ = venv.step(actions[t])
        ends.append((term | trunc).tolist())
    assert [t for t, e in enumerate(ends) if any(e)] == [11, 24]  # 12 steps, the reset step, 12 steps
    o, _ = env.reset(seed=5)
    np.testing.assert_allclose(o, _make(2, **kwargs).reset(seed=4)[0][1], atol=1e-9)  # copy 1 = seed 4 + 1
