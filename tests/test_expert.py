"""The expert on the paper's scenario and on random ones (SPEC 5-7)."""

import numpy as np
import pytest

import fleet_env
from fleet_env import formation as fm
from fleet_env.leader import schedule
from baselines.expert import ExpertPolicy
from fleet_env.metrics import EpisodeRecorder


def _episode(env, policy, seed):
    obs, infos = env.reset(seed=seed)
    policy.reset(seed=seed)
    rec = EpisodeRecorder(env)
    rec.reset(infos)
    actions_seen = []
    while env.agents:
        actions = policy.act(obs, infos)
        actions_seen.append(np.stack(list(actions.values())))
        obs, rewards, terms, truncs, infos = env.step(actions)
        rec.record(infos, rewards)
    return rec, np.concatenate(actions_seen)


@pytest.fixture(scope="module")
def paper_oracle():
    env = fleet_env.parallel_env("paper")
    rec, actions = _episode(env, ExpertPolicy(env, "oracle"), seed=0)
    return env, rec, actions


def test_paper_expert_is_collision_free_and_keeps_its_distance(paper_oracle):
    env, rec, _ = paper_oracle
    fleet = rec.summary()["fleet"]
    assert fleet["collision_free"] and fleet["collisions"] == 0
    assert fleet["min_vehicle_distance"] >= 2.0  # d_T_min
    assert fleet["route_completion"] > 0.98


def test_paper_expert_commands_within_limits(paper_oracle):
    env, rec, actions = paper_oracle
    assert np.all(np.abs(actions) <= 1.0)
    p = env.params
    for row in rec.rows.values():
        cmd = np.asarray(row["cmd"])
        assert np.all((cmd[:, 0] >= 0) & (cmd[:, 0] <= p.v_max))
        assert np.all(np.abs(cmd[:, 1]) <= p.gamma_max + 1e-12)


def test_paper_expert_tracking_after_settling(paper_oracle):
    """Measured (seed 0): after the first 10 s the error stays below 0.76 m (its peaks come when a
    reconfiguration starts moving the targets sideways), mean 0.15 m; bounds asserted: 1.0 m and 0.25 m."""
    env, rec, _ = paper_oracle
    for row in rec.rows.values():
        err = np.asarray(row["err"])[100:]
        assert err.max() < 1.0
        assert err.mean() < 0.25


def test_paper_reconfigures_both_ways(paper_oracle):
    env, rec, _ = paper_oracle
    recs = rec.summary()["fleet"]["reconfigurations"]
    assert [(r["from"], r["to"]) for r in recs] == [("triangle", "line"), ("line", "triangle")]
    assert all(r["end_s"] is not None for r in recs)
    for r in recs:
        # the 5 % settling time the leader plans with (its time scale, with a leader fast enough)
        F_from, F_to = (env.scenario.formations[r[k]] for k in ("from", "to"))
        _, settle = schedule(fm.PAPER_A, F_from, F_to, env.scenario.sfr_tolerance, env.scenario.max_rate, env.dt)
        assert r["settling_time_s"] == pytest.approx(settle, abs=0.2)
        assert 12.0 < settle < 22.1  # faster than eq. (7)'s own 22.1 s (its tail runs faster), not abrupt


def test_paper_expert_with_lidar_only():
    env = fleet_env.parallel_env("paper")
    rec, _ = _episode(env, ExpertPolicy(env, "lidar"), seed=0)
    fleet = rec.summary()["fleet"]
    assert fleet["collision_free"] and fleet["min_vehicle_distance"] >= 2.0


def test_lidar_expert_uses_observations_only():
    env = fleet_env.parallel_env("paper", max_steps=400)
    a, b = ExpertPolicy(env, "lidar"), ExpertPolicy(env, "lidar")
    obs, infos = env.reset(seed=1)
    while env.agents:
        with_infos, without = a.act(obs, infos), b.act(obs, None)
        for agent in with_infos:
            np.testing.assert_array_equal(with_infos[agent], without[agent])
        obs, _, _, _, infos = env.step(with_infos)


def test_oracle_expert_needs_infos():
    env = fleet_env.parallel_env("paper")
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="infos"):
        ExpertPolicy(env, "oracle").act(obs)
    with pytest.raises(ValueError, match="perception"):
        ExpertPolicy(env, "sonar")


def test_expert_on_random_scenarios_is_collision_free():
    """20 seeds with 1 to 6 followers (all shapes, obstacles on and beside the route, corridors)."""
    results = []
    for seed in range(20):
        n = 1 + seed % 6
        env = fleet_env.parallel_env("random", scenario_options={"n_followers": n})
        rec, _ = _episode(env, ExpertPolicy(env, "oracle"), seed=seed)
        fleet = rec.summary()["fleet"]
        results.append(fleet["collision_free"])
        assert fleet["route_completion"] > 0.9 or not fleet["collision_free"]
    assert np.mean(results) >= 0.95, results
