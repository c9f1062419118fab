"""Link and localisation conditions: each changes what a follower sees; the ideal default does not."""

import numpy as np
import pytest

import fleet_env
from baselines.expert import ExpertPolicy


def _rollout(steps=120, seed=0, **conditions):
    env = fleet_env.parallel_env("paper", conditions=conditions, max_steps=steps + 5)
    expert = ExpertPolicy(env, "oracle")  # it acts on what it sees, so the conditions shape the run too
    obs, infos = env.reset(seed=seed)
    out = [(obs, infos, env.world.pose.copy())]
    for _ in range(steps):
        obs, _, _, _, infos = env.step(expert.act(obs, infos))
        out.append((obs, infos, env.world.pose.copy()))
    return env, out


def _error_to(target_pose, pose):
    """(e_x, e_y, e_theta) of target_pose seen from pose."""
    dx, dy = target_pose[0] - pose[0], target_pose[1] - pose[1]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.array([c * dx + s * dy, c * dy - s * dx]), target_pose[2] - pose[2]


def test_ideal_default_sees_the_true_target():
    env, out = _rollout()
    for obs, infos, pose in out:
        for i, a in enumerate(env.possible_agents):
            exy, eth = _error_to(infos[a]["target_pose"], pose[i + 1])
            np.testing.assert_allclose(obs[a][:2], exy, atol=1e-5)
            np.testing.assert_allclose(obs[a][2:4], [np.sin(eth), np.cos(eth)], atol=1e-6)
            assert infos[a]["broadcast_age"] == 0
    _, zero = _rollout(latency_steps=0, packet_loss=0.0)
    for (o1, *_), (o2, *_) in zip(out, zero):
        for a in o1:
            np.testing.assert_array_equal(o1[a], o2[a])


def test_latency_shows_the_target_of_L_steps_ago():
    L = 3
    env, out = _rollout(latency_steps=L)
    for k in range(L + 1, len(out)):
        obs, infos, pose = out[k]
        for i, a in enumerate(env.possible_agents):
            old_target = out[k - L][1][a]["target_pose"]
            exy, _ = _error_to(old_target, pose[i + 1])
            np.testing.assert_allclose(obs[a][:2], exy, atol=1e-5)
            assert infos[a]["broadcast_age"] == L
            if k >= 40:  # the leader has sped up (0.5 m/s^2): it matters
                assert np.linalg.norm(old_target[:2] - infos[a]["target_pose"][:2]) > 0.05


def test_packet_loss_keeps_the_last_broadcast():
    env, out = _rollout(packet_loss=1.0)
    first = out[0][1]["follower_0"]["target_pose"]
    for obs, infos, pose in out[1:]:
        exy, _ = _error_to(first, pose[1])
        np.testing.assert_allclose(obs["follower_0"][:2], exy, atol=1e-5)
    assert out[-1][1]["follower_0"]["broadcast_age"] == len(out) - 1
    env, out = _rollout(steps=400, packet_loss=0.3)
    stale = np.mean([infos["follower_1"]["broadcast_age"] > 0 for _, infos, _ in out[1:]])
    assert 0.2 < stale < 0.4


@pytest.mark.parametrize("kind", ["broadcast_position_std", "localisation_position_std"])
def test_noise_perturbs_the_observed_error_with_its_std(kind):
    env, out = _rollout(steps=300, **{kind: 0.1})
    diffs = []
    for obs, infos, pose in out[1:]:
        exy, _ = _error_to(infos["follower_0"]["target_pose"], pose[1])
        diffs.append(obs["follower_0"][:2] - exy)
    d = np.asarray(diffs)
    assert np.abs(d.mean(axis=0)).max() < 0.03
    assert 0.08 < d.std() < 0.12
    # the lidar is relative: it reads the scene as it is, whatever the follower believes
    lidar = env.observation_layout["lidar"]
    for obs, _, pose in out[::50]:
        ranges = env.lidar.scan(pose, env.params, env.world.geometry, None, sensors=[1])[0]
        np.testing.assert_allclose(obs["follower_0"][lidar], ranges, rtol=1e-6)


def test_conditions_are_seeded_and_validated():
    _, a = _rollout(packet_loss=0.5, broadcast_position_std=0.2, localisation_heading_std=0.05)
    _, b = _rollout(packet_loss=0.5, broadcast_position_std=0.2, localisation_heading_std=0.05)
    for (o1, *_), (o2, *_) in zip(a, b):
        for k in o1:
            np.testing.assert_array_equal(o1[k], o2[k])
    with pytest.raises(ValueError, match="conditions.packet_loss"):
        fleet_env.parallel_env("paper", conditions={"packet_loss": 1.5})
    with pytest.raises(ValueError, match="conditions.latency_steps"):
        fleet_env.parallel_env("paper", conditions={"latency_steps": -1})
    with pytest.raises(ValueError, match="unknown config key 'conditions.latency'"):
        fleet_env.parallel_env("paper", conditions={"latency": 3})
