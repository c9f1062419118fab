"""TorchRL on the batch engine (fleet_env.torchrl_env, the torchrl extra): specs, partial resets that keep
copy k equal to parallel_env from seed + k, and a MAPPO collector with a few ClipPPOLoss updates."""

import warnings

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

import fleet_env  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from torchrl.envs.utils import check_env_specs

    from fleet_env.torchrl_env import FleetTorchRLEnv


@pytest.mark.parametrize("scenario, kwargs", [("paper", {}), ("random", {"scenario_options": {"n_followers": 3}})])
def test_the_batched_env_passes_check_env_specs(scenario, kwargs):
    env = FleetTorchRLEnv(3, scenario, max_steps=20, **kwargs)
    check_env_specs(env)
    plain = fleet_env.parallel_env(scenario, **kwargs)
    assert env.batch_size == torch.Size([3]) and env.n_agents == plain.n_followers
    assert env.observation_spec["state"].shape == (3,) + plain.state_space.shape


def test_partial_resets_keep_copy_k_equal_to_parallel_env_from_seed_plus_k():
    kwargs = {"scenario_options": {"n_followers": 2}, "max_steps": 30}
    env = FleetTorchRLEnv(3, "random", **kwargs)
    env.set_seed(20)
    td = env.rollout(45, policy=lambda td: td.set(env.action_key, torch.full((3, 2, 2), 0.3)), break_when_any_done=False)
    obs = td["next", "follower", "observation"].numpy()  # (3, 45, 2, D)
    assert td["next", "done"].sum() == 3  # every copy ended once on the way (at step 30) and was reset
    for k in range(3):
        plain = fleet_env.parallel_env("random", **kwargs)
        o, _ = plain.reset(seed=20 + k)
        mine = []
        for _ in range(45):
            if not plain.agents:
                o, _ = plain.reset()
            o, *_ = plain.step({a: np.full(2, 0.3, np.float32) for a in plain.agents})
            mine.append(np.stack(list(o.values())))
        np.testing.assert_allclose(obs[k], np.asarray(mine), atol=1e-6)  # float32 observations: the same values


def test_a_mappo_collector_trains_on_it():
    from tensordict.nn import TensorDictModule
    from tensordict.nn.distributions import NormalParamExtractor
    from torch import nn
    from torchrl.collectors import Collector
    from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    torch.manual_seed(0)
    env = FleetTorchRLEnv(4, "paper", max_steps=30)
    N, D = env.n_agents, env.observation_spec["follower", "observation"].shape[-1]
    net = nn.Sequential(MultiAgentMLP(n_agent_inputs=D, n_agent_outputs=4, n_agents=N, centralised=False, share_params=True, depth=2, num_cells=32),
                        NormalParamExtractor())
    actor = ProbabilisticActor(TensorDictModule(net, in_keys=[("follower", "observation")], out_keys=[("follower", "loc"), ("follower", "scale")]),
                               in_keys=[("follower", "loc"), ("follower", "scale")], out_keys=[env.action_key], distribution_class=TanhNormal,
                               distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=True)
    critic = TensorDictModule(MultiAgentMLP(n_agent_inputs=D, n_agent_outputs=1, n_agents=N, centralised=True, share_params=True, depth=2, num_cells=32),
                              in_keys=[("follower", "observation")], out_keys=[("follower", "state_value")])
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, clip_epsilon=0.2, entropy_coeff=0.0, normalize_advantage=False)
    loss.set_keys(reward=env.reward_key, action=env.action_key, value=("follower", "state_value"), done=("follower", "done"),
                  terminated=("follower", "terminated"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    opt = torch.optim.Adam(loss.parameters(), 3e-4)
    before = [p.detach().clone() for p in actor.parameters()]
    ends = 0
    for td in Collector(env, actor, frames_per_batch=4 * 40, total_frames=4 * 40 * 2):
        ends += int(td["next", "done"].sum())
        with torch.no_grad():
            loss.value_estimator(td, params=loss.critic_network_params, target_params=loss.target_critic_network_params)
        for _ in range(2):
            out = loss(td.reshape(-1))
            total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
            assert torch.isfinite(total)
            opt.zero_grad()
            total.backward()
            opt.step()
    assert ends >= 8  # episodes of 30 steps in 80: every copy was reset mid-batch
    assert any(not torch.equal(p, q) for p, q in zip(before, actor.parameters()))


def test_a_partial_reset_resets_only_the_masked_copies():
    kwargs = {"scenario_options": {"n_followers": 2}, "max_steps": 30}
    env = FleetTorchRLEnv(3, "random", **kwargs)
    env.set_seed(40)
    td = env.reset()
    for _ in range(5):
        td = env.step(td.set(env.action_key, torch.zeros(3, 2, 2)))["next"].clone()
    kept = td["follower", "observation"].clone()
    mask = torch.tensor([[False], [True], [False]])
    out = env.reset(td.clone().set("_reset", mask))  # (as a collector asks: the step's outputs with the mask)
    torch.testing.assert_close(out["follower", "observation"][[0, 2]], kept[[0, 2]])  # the others as they were
    plain = fleet_env.parallel_env("random", **kwargs)
    plain.reset(seed=41)
    for _ in range(5):
        plain.step({a: np.zeros(2, np.float32) for a in plain.agents})
    o, _ = plain.reset()  # copy 1 from its own generator, as the single env goes on
    np.testing.assert_allclose(out["follower", "observation"][1].numpy(), np.stack(list(o.values())), atol=1e-6)
