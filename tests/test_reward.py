"""The reward ranks followers by how well they follow, at every distance (env v4's tracking terms)."""

from types import SimpleNamespace

import numpy as np

import fleet_env
from baselines.expert import ExpertPolicy
from baselines.simple import Offset
from fleet_env.config import RewardConfig
from fleet_env.terms import rewards


def _reward_at(d: np.ndarray) -> np.ndarray:
    view = SimpleNamespace(true_distance=d, true_cos_heading_error=np.ones_like(d), jerk=np.zeros_like(d),
                           collided=np.zeros(d.shape, dtype=bool))
    return rewards(view, RewardConfig())[0]


def test_the_reward_falls_with_the_distance_steeply_near_zero_and_still_at_five_metres():
    d = np.linspace(0.0, 9.99, 2000)[None]
    r = _reward_at(d)[0]
    assert np.all(np.diff(r) < 0)  # strictly decreasing out to tracking_clip
    slope = lambda x: float((_reward_at(np.array([[x + 1e-4]])) - _reward_at(np.array([[x]])))[0, 0] / 1e-4)  # noqa: E731
    assert slope(0.0) < -6.7  # w_precision / precision_scale (6.67 / m) + the linear terms (0.13 / m)
    assert -0.2 < slope(5.0) < -0.1  # the linear terms (tracking and the shaping inside p): a gradient back
    gap = float((_reward_at(np.array([[0.03]])) - _reward_at(np.array([[0.3]])))[0, 0])
    assert gap > 0.6  # 0.03 m against 0.3 m: the v3 reward gave 0.054


def test_on_a_fixed_episode_the_expert_earns_clearly_more_than_a_follower_at_ten_times_its_error():
    def per_step(policy_of):
        env = fleet_env.parallel_env("paper", max_steps=400)
        policy = policy_of(env)
        obs, infos = env.reset(seed=0)
        out, err = [], []
        while env.agents:
            obs, r, _, _, infos = env.step(policy.act(obs, infos))
            out += list(r.values())
            err += [i["tracking_error"] for i in infos.values()]
        return np.mean(out), np.mean(err[200:])  # (the error once settled)

    r_expert, e_expert = per_step(lambda env: ExpertPolicy(env, "oracle"))
    r_off, e_off = per_step(lambda env: Offset(ExpertPolicy(env, "oracle"), 0.3))
    assert e_expert < 0.05 and 0.25 < e_off < 0.35
    assert r_expert - r_off > 0.3 * r_off  # (v3: 6.7 %)
