"""RLlib (the ``rllib`` extra, in its own environment: ``.ci/run`` makes it): one PPO iteration with one
shared policy trains locally and checkpoints, the checkpoint acts as a benchmark policy, and render()
works through RLlib's ParallelPettingZooEnv."""

import os
import warnings

import numpy as np
import pytest

import fleet_env

ray = pytest.importorskip("ray")


def test_one_rllib_iteration_trains_checkpoints_and_acts(tmp_path):
    from fleet_env.cli import main
    from fleet_env.rollout import make_policy

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = tmp_path / "run"
        assert main(["train", "rllib", "--iterations", "1", "--train-batch", "400", "--max-steps", "100", "--out", str(out)]) == 0
        assert (out / "checkpoint").is_dir() and (out / "config.json").exists()
        env = fleet_env.parallel_env("paper", max_steps=10)
        policy = make_policy(f"rllib:{out}", env)
        obs, infos = env.reset(seed=0)
        while env.agents:
            actions = policy.act(obs, infos)
            assert all(a.shape == (2,) and np.all(np.abs(a) <= 1) for a in actions.values())
            obs, _, _, _, infos = env.step(actions)
    ray.shutdown()


def test_render_works_through_rllibs_wrapper():
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    pytest.importorskip("pygame")
    wrapped = ParallelPettingZooEnv(fleet_env.parallel_env("paper", render_mode="rgb_array"))
    wrapped.reset(seed=0)
    frame = wrapped.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8


def test_a_bad_scenario_is_one_line(capsys):
    from fleet_env.cli import main

    assert main(["train", "rllib", "--scenario", "papr", "--iterations", "1"]) == 2
    assert "unknown scenario 'papr'" in capsys.readouterr().err
