"""Training: BC fits the expert, a short run beats an untrained policy, save/load round trip, Follower-v1
with plain SB3 PPO, trained models in the benchmark."""

import gymnasium
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
from stable_baselines3 import PPO  # noqa: E402

import fleet_env  # noqa: E402
from baselines import make_policy  # noqa: E402
from fleet_env.metrics import EpisodeRecorder  # noqa: E402
from training.bc import train_bc  # noqa: E402
from training.common import POLICY_KWARGS, LearnedPolicy, make_vec_env, save_run  # noqa: E402


@pytest.fixture(scope="module")
def bc_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bc")
    config = train_bc(episodes=2, epochs=25, out=out, max_steps=600, seed=0)
    return out, config


def _tracking(policy, steps=400, seed=3):
    env = fleet_env.parallel_env("paper", max_steps=steps, termination={"end_on_collision": False})
    obs, infos = env.reset(seed=seed)
    rec = EpisodeRecorder(env)
    rec.reset(infos)
    while env.agents:
        obs, rewards, *_, infos = env.step(policy.act(obs, infos))
        rec.record(infos, rewards)
    return rec.summary()["fleet"]["mean_tracking_error"]


def test_bc_fits_the_expert_actions(bc_run):
    out, config = bc_run
    assert config["samples"] == 2 * 600 * 2
    assert config["loss_last"] < config["loss_first"] / 10  # an order of magnitude
    data = np.load(out / "demos.npz")
    assert data["obs"].shape == (2400, fleet_env.parallel_env("paper").observation_space("follower_0").shape[0])
    assert data["actions"].shape == (2400, 2) and np.abs(data["actions"]).max() <= 1.0


def test_a_short_training_run_tracks_better_than_an_untrained_policy(bc_run, tmp_path):
    out, _ = bc_run
    trained = _tracking(LearnedPolicy(None, out))
    vec = make_vec_env("paper", 1)
    save_run(PPO("MlpPolicy", vec, seed=0, policy_kwargs=POLICY_KWARGS, device="cpu"), vec, tmp_path, {})
    untrained = _tracking(LearnedPolicy(None, tmp_path))
    assert trained < 0.5 * untrained


def test_save_load_round_trip_reproduces_actions(tmp_path):
    vec = make_vec_env("paper", 1)
    model = PPO("MlpPolicy", vec, seed=1, n_steps=64, batch_size=64, n_epochs=1, policy_kwargs=POLICY_KWARGS, device="cpu")
    model.learn(128)
    save_run(model, vec, tmp_path, {"test": True})
    env = fleet_env.parallel_env("paper")
    obs, _ = env.reset(seed=0)
    loaded = LearnedPolicy(env, tmp_path).act(obs)
    raw = np.stack([obs[a] for a in obs]).astype(np.float32)
    expected, _ = model.predict(vec.normalize_obs(raw), deterministic=True)
    for i, a in enumerate(obs):
        np.testing.assert_array_equal(loaded[a], np.clip(expected[i], -1, 1).astype(np.float32))


def test_ppo_fine_tunes_from_bc(bc_run, tmp_path):
    from training.ppo import train_ppo

    out, _ = bc_run
    config = train_ppo(timesteps=1024, out=tmp_path, copies=1, init_from=out, eval_every=10**9, progress=False, n_steps=128, batch_size=128, n_epochs=1, max_steps=200)
    assert config["transitions_per_second"] > 0
    assert (tmp_path / "model.zip").exists() and (tmp_path / "vecnormalize.pkl").exists() and (tmp_path / "config.json").exists()


def test_follower_v1_trains_with_plain_sb3_ppo():
    env = gymnasium.make("fleet_env/Follower-v1", max_steps=50)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(128)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.shape == action.shape


def test_trained_policies_in_the_benchmark(bc_run):
    from fleet_env import benchmark as bm

    out, _ = bc_run
    result = bm.benchmark([f"bc:{out}"], "tiny", episodes=1, workers=1, progress=False)
    assert {r["policy"] for r in result["table"]} == {f"bc:{out}"}
    with pytest.raises(ValueError, match="no trained model"):
        make_policy("ppo:/nonexistent", fleet_env.parallel_env("paper"))
