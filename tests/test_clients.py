"""Clients without adapters: TorchRL's PettingZooWrapper (the ``torchrl`` extra)."""

import warnings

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
