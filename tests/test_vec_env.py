"""The SB3 VecEnv adapter: seeding, copies, auto-reset, truncation flags, wrappers, worker processes."""

import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3")
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize  # noqa: E402

from training.vec_env import FleetVecEnv  # noqa: E402


def _params(model):
    return np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])


def test_ppo_with_the_same_seed_gives_identical_parameters():
    runs = []
    for _ in range(2):
        env = VecNormalize(VecMonitor(FleetVecEnv(2, "paper", max_steps=100)))
        model = PPO("MlpPolicy", env, seed=0, n_steps=64, batch_size=64, n_epochs=2, device="cpu")
        model.learn(256)
        runs.append(_params(model))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_rows_copies_and_seeds():
    env = FleetVecEnv(3, "random", scenario_options={"n_followers": 2}, max_steps=50)
    assert env.num_envs == 6
    env.seed(7)
    obs = env.reset()
    assert obs.shape == (6,) + env.observation_space.shape
    assert not np.array_equal(obs[0], obs[2]) and not np.array_equal(obs[2], obs[4])  # copies differ
    env.seed(7)
    np.testing.assert_array_equal(env.reset(), obs)  # and repeat


def test_auto_reset_terminal_observation_and_truncation():
    env = FleetVecEnv(2, "paper", max_steps=5)
    env.seed(0)
    env.reset()
    zero = np.zeros((env.num_envs, 2), dtype=np.float32)
    for k in range(5):
        obs, rewards, dones, infos = env.step(zero)
    assert dones.all()
    for row, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == env.observation_space.shape
        assert not np.array_equal(info["terminal_observation"], obs[row])  # obs is the new episode's
    first = env.reset()
    np.testing.assert_allclose(obs[:, :2], first[:, :2], atol=1e-6)


def test_collision_is_not_a_truncation():
    env = FleetVecEnv(1, "paper", max_steps=300)
    env.seed(0)
    env.reset()
    # follower_1 (left) steers hard right into follower_0: a collision ends the episode
    for _ in range(200):
        obs, rewards, dones, infos = env.step(np.array([[-1.0, 0.0], [1.0, -1.0]], dtype=np.float32))
        if dones.any():
            break
    assert dones.all() and not any(i["TimeLimit.truncated"] for i in infos)
    assert any(i["collision"] for i in infos)


def test_worker_processes_give_the_same_rollout():
    local = FleetVecEnv(2, "random", scenario_options={"n_followers": 2}, max_steps=30)
    remote = FleetVecEnv(2, "random", workers=2, scenario_options={"n_followers": 2}, max_steps=30)
    try:
        for env in (local, remote):
            env.seed(3)
        a, b = local.reset(), remote.reset()
        np.testing.assert_array_equal(a, b)
        rng = np.random.default_rng(0)
        for _ in range(40):
            act = rng.uniform(-1, 1, (4, 2)).astype(np.float32)
            ra, rb = local.step(act), remote.step(act)
            for x, y in zip(ra[:3], rb[:3]):
                np.testing.assert_array_equal(x, y)
    finally:
        remote.close()


def test_bad_arguments():
    with pytest.raises(ValueError, match="n_copies"):
        FleetVecEnv(0)
    with pytest.raises(ValueError, match="workers"):
        FleetVecEnv(2, workers=1)
    env = FleetVecEnv(1)
    env.reset()
    with pytest.raises(ValueError, match="actions must have shape"):
        env.step(np.zeros((3, 2)))


def test_only_the_collider_row_is_terminated():
    """follower_0 runs into the leader: its row ends terminated, follower_1's row truncated (bootstrapped)."""
    env = FleetVecEnv(1, "paper", max_steps=300)
    env.seed(0)
    env.reset()
    for _ in range(200):
        obs, rewards, dones, infos = env.step(np.array([[1.0, 0.1], [-1.0, 0.0]], dtype=np.float32))
        if dones.any():
            break
    assert dones.all() and infos[0]["collision"] and not infos[1]["collision"]
    assert infos[0]["TimeLimit.truncated"] is False and infos[1]["TimeLimit.truncated"] is True


def test_a_mixture_of_scenarios_draws_distinct_training_seeds_only():
    from fleet_env.benchmark import BENCHMARK_SEED_BASE, EVAL_SEEDS, TRAIN_SEEDS

    env = FleetVecEnv(6, "paper,random:2,random:4", max_steps=3)
    assert env.copy_labels == ["paper", "random:2", "random:4"] * 2
    assert env.num_envs == 2 * (2 + 2 + 4) and list(env.offsets) == [0, 2, 4, 8, 10, 12, 16]
    seen = []
    for venv, _ in env._local.groups:  # record every reset's seed (each reset draws its copy's layout with it)
        orig = venv.engine.draw_layout

        def spy(c, seed, _orig=orig):
            seen.append(seed)
            return _orig(c, seed)

        venv.engine.draw_layout = spy
    env.seed(3)
    env.reset()
    for _ in range(3 * 4):  # four episodes of three steps per copy
        env.step(np.zeros((env.num_envs, 2), dtype=np.float32))
    assert len(seen) == 6 * 5 and len(set(seen)) == len(seen)  # distinct for every copy and episode
    assert all(s in TRAIN_SEEDS and s not in EVAL_SEEDS and s < BENCHMARK_SEED_BASE for s in seen)



def test_a_mixture_s_rows_are_each_copy_s_env_played_alone():
    """Row r of the SB3 env is its copy's follower, as the single env reset with that copy's seed plays it
    (observations, rewards, dones, light infos, and the terminal observation of an ended episode)."""
    import fleet_env
    from training.mixture import episode_seed, parse

    env = FleetVecEnv(4, "random:2,random:3", max_steps=4)
    parts = parse("random:2,random:3", max_steps=4)
    env.seed(5)
    obs = env.reset()
    singles = []
    for k in range(4):
        single = fleet_env.parallel_env(**parts[k % 2].kwargs)
        o, _ = single.reset(seed=episode_seed(5, k, 4, 0))
        np.testing.assert_array_equal(obs[env.offsets[k] : env.offsets[k + 1]], np.stack(list(o.values())))
        singles.append(single)
    rng = np.random.default_rng(0)
    for t in range(4):
        actions = rng.uniform(-1, 1, (env.num_envs, 2)).astype(np.float32)
        obs, rewards, dones, infos = env.step(actions)
        for k, single in enumerate(singles):
            rows = range(env.offsets[k], env.offsets[k + 1])
            o, r, term, trunc, inf = single.step({a: actions[row] for a, row in zip(single.agents, rows)})
            for a, row in zip(o, rows):
                assert rewards[row] == np.float32(r[a]) and dones[row] == (t == 3)
                assert infos[row]["tracking_error"] == inf[a]["tracking_error"] and infos[row]["collision"] == inf[a]["collision"]
                if t == 3:
                    np.testing.assert_array_equal(infos[row]["terminal_observation"], o[a])
                    assert infos[row]["TimeLimit.truncated"] is True
                else:
                    np.testing.assert_array_equal(obs[row], o[a])


def test_fewer_copies_than_parts_is_rejected():
    with pytest.raises(ValueError, match="n_copies = 3 is fewer than the mixture's 7 parts"):
        FleetVecEnv(3, "standard")


def test_a_mixture_with_different_observation_sizes_is_rejected():
    with pytest.raises(ValueError, match=r"mixture parts 'paper' and 'random n_followers=2' have different observation sizes \(58 and 74\)"):
        FleetVecEnv(2, ["paper", {"scenario": "random", "scenario_options": {"n_followers": 2}, "observation": {"lidar": {"n_beams": 32}}}])
    with pytest.raises(ValueError, match="mixture part 'papr': unknown scenario 'papr'"):
        FleetVecEnv(2, "paper,papr")
    with pytest.raises(ValueError, match="follower count"):
        FleetVecEnv(2, "random:x")


def test_the_standard_mixture_is_the_benchmark_suite():
    from fleet_env.benchmark import SUITES
    from training.mixture import parse

    parts = parse("standard")
    assert [p.label for p in parts] == [c.label for c in SUITES["standard"][0]]
    assert [p.kwargs["scenario"] for p in parts] == [c.scenario for c in SUITES["standard"][0]]


def test_a_mixture_rolls_out_in_worker_processes_as_in_process():
    local = FleetVecEnv(3, "paper,random:3", max_steps=20)
    remote = FleetVecEnv(3, "paper,random:3", workers=2, max_steps=20)
    try:
        rng = np.random.default_rng(0)
        local.seed(1), remote.seed(1)
        np.testing.assert_array_equal(local.reset(), remote.reset())
        for _ in range(25):
            act = rng.uniform(-1, 1, (local.num_envs, 2)).astype(np.float32)
            a, b = local.step(act), remote.step(act)
            for x, y in zip(a[:3], b[:3]):
                np.testing.assert_array_equal(x, y)
    finally:
        remote.close()
