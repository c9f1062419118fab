"""Clients without adapters: TorchRL's PettingZooWrapper (the ``torchrl`` extra)."""

import warnings

import numpy as np
import pytest

import fleet_env


@pytest.mark.parametrize("scenario, kwargs", [("paper", {}), ("random", {"scenario_options": {"n_followers": 3}})])
def test_torchrl_wraps_the_env_checks_its_specs_and_rolls_out(scenario, kwargs):
    pytest.importorskip("torchrl")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from torchrl.envs import PettingZooWrapper
        from torchrl.envs.utils import check_env_specs

        env = PettingZooWrapper(env=fleet_env.parallel_env(scenario, max_steps=30, **kwargs), return_state=True)
        check_env_specs(env)
        td = env.rollout(45, break_when_any_done=False)  # through a reset (and, on random, another layout)
    plain = fleet_env.parallel_env(scenario, **kwargs)
    assert td.batch_size[0] == 45
    assert td["state"].shape == (45,) + plain.state_space.shape
    assert td["follower", "observation"].shape == (45, plain.n_followers) + plain.observation_space("follower_0").shape
    assert td["next", "follower", "info", "tracking_error"].shape == (45, plain.n_followers)


def test_record_writes_a_minari_dataset_that_train_bc_reads(tmp_path, monkeypatch):
    pytest.importorskip("minari")
    pytest.importorskip("stable_baselines3")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    from fleet_env.cli import main
    from training.bc import train_bc
    from training.datasets import load_minari

    assert main(["record", "--dataset-id", "fleet/paper-test-v0", "--episodes", "2", "--max-steps", "40"]) == 0
    data = load_minari("fleet/paper-test-v0")
    assert data["obs"].shape == (80, 58) and data["actions"].shape == (80, 2)
    # the actions are the expert's for those observations
    from fleet_env.control.expert import ExpertPolicy

    env = fleet_env.parallel_env("paper", max_steps=40)
    expert = ExpertPolicy(env)
    obs, infos = env.reset(seed=0)
    for t in range(40):
        act = expert.act(obs, infos)
        np.testing.assert_array_equal(data["actions"][t], act["follower_0"])
        obs, _, _, _, infos = env.step(act)
    config = train_bc("paper", out=tmp_path / "bc", epochs=2, dataset="fleet/paper-test-v0", max_steps=40, progress=False)
    assert config["samples"] == 80 and (tmp_path / "bc" / "model.json").exists()
    assert main(["record", "--dataset-id", "fleet/paper-test-v0", "--episodes", "1"]) == 2  # it exists already
    import minari

    ep = next(minari.load_dataset("fleet/paper-test-v0").iterate_episodes())  # the infos are stored, one per observation
    assert len(ep.infos["tracking_error"]) == 41 and ep.infos["collision"].dtype == bool
    np.testing.assert_array_equal(ep.infos["expert_action"][:-1], ep.actions)


def test_every_follower_info_has_the_same_keys_the_last_included():
    """Minari's DataCollector(record_infos=True) stacks infos as one pytree: every step's keys must match."""
    import gymnasium

    env = gymnasium.make("fleet_env/Follower-v4", max_steps=5)
    _, info = env.reset(seed=0)
    keys = [set(info)]
    done = False
    while not done:
        _, _, term, trunc, info = env.step(info["expert_action"])
        keys.append(set(info))
        done = term or trunc
    assert len(keys) == 6 and all(k == keys[0] for k in keys) and "expert_action" in keys[0]
