"""The expert on the paper's scenario and on random ones (SPEC 5-7)."""

import numpy as np
import pytest

import fleet_env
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


def test_the_steering_margin_keeps_the_expert_off_its_steering_lock_on_paper(paper_oracle):
    """With the leader's limits for 1.15 r_c_min the inner follower's target turns at 3.25 m, so no follower
    needs its 30 deg lock (with the paper's own bound follower 2 sat there twice for ~3 s): at most 1 % of
    the steps at full steering or full speed."""
    _, rec, _ = paper_oracle
    for f in rec.summary()["followers"].values():
        assert f["saturation"] <= 0.01


def test_paper_expert_is_collision_free_and_keeps_its_distance(paper_oracle):
    env, rec, _ = paper_oracle
    fleet = rec.summary()["fleet"]
    assert fleet["collision_free"] and fleet["collisions"] == 0
    assert fleet["min_vehicle_distance"] >= 2.0  # d_T_min
    assert fleet["route_completion"] > 0.98


def test_paper_expert_commands_are_smooth(paper_oracle):
    """The expert's own commands (its rate actions, before they are clipped to the actuator window) stay
    inside the window: its steering never asks for more than 0.1 rad of change per 0.1 s step, its speed
    for more than 0.3 m/s only while ramping up from rest (the paper's 1 m start gap asks for 0.5 m/s)."""
    env, rec, actions = paper_oracle
    a = actions.reshape(-1, env.n_followers, 2)
    assert np.abs(a[..., 1]).max() < 0.999
    saturated = np.flatnonzero((np.abs(a[..., 0]) >= 0.999).any(axis=1))
    assert saturated.max(initial=0) < 10  # the first second only


def test_paper_expert_tracking_after_settling(paper_oracle):
    """Measured (seed 0): after the first 10 s the error stays below 0.06 m, 0.02 m while reconfiguring
    (the targets' velocities carry the full formation rate, and the SFR starts smoothly); bounds asserted:
    0.5 m while reconfiguring (issue 11), 0.2 m overall, mean 0.05 m."""
    env, rec, _ = paper_oracle
    reconf = np.asarray(rec.reconfiguring)[100:]
    for row in rec.rows.values():
        err = np.asarray(row["err"])[100:]
        assert err[reconf].max() <= 0.5 and reconf.sum() > 300
        assert err.max() < 0.2
        assert err.mean() < 0.05


def test_paper_reconfigures_both_ways(paper_oracle):
    env, rec, _ = paper_oracle
    recs = rec.summary()["fleet"]["reconfigurations"]
    assert [(r["from"], r["to"]) for r in recs] == [("triangle", "line"), ("line", "triangle")]
    assert all(r["end_s"] is not None for r in recs)
    for r in recs:
        # the 5 % settling time the leader plans with (its clock, the leader driving straight at cruise)
        settle = env.leader.plan.settle[(r["from"], r["to"])]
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


@pytest.mark.slow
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


def _lane_box(y):
    """The paper's layout with its box moved onto a follower's lane and no narrow formation to ask for."""
    import dataclasses

    from fleet_env.world import Box, Scene

    base = fleet_env.scenarios.make_spec("paper").build(None)
    return dataclasses.replace(base, scene=Scene(obstacles=(Box((45.0, y), (2.0, 2.0)),)), narrow=None, zones=())


@pytest.mark.parametrize("perception", ["oracle", "lidar"])
def test_a_box_on_a_followers_own_lane_is_avoided_in_time(perception):
    """The follower tracks well (its target ~0.1 m ahead), so the paper's segment test would fire only with
    the target inside the inflated ellipse; the previewed path fires it seconds ahead: no contact, and the
    follower is back on its target afterwards."""
    env = fleet_env.parallel_env(_lane_box(-3.0), max_steps=900)
    rec, _ = _episode(env, ExpertPolicy(env, perception), seed=0)
    fleet = rec.summary()["fleet"]
    assert fleet["collision_free"]
    err = np.asarray(rec.rows["follower_0"]["err"])
    assert err.max() > 1.0  # it did swerve off its target
    assert err[-100:].max() < 0.3  # and came back


@pytest.mark.parametrize("seed, n", [(400004, 5), (400014, 3), (50075, 6)])
def test_no_orbit_and_no_contact_on_the_reported_layouts(seed, n):
    """Seeds where a follower used to orbit an obstacle its target had left (errors of 11-12 m, then a
    contact) or where targets came within 2.09 m of each other: now collision-free, and after 20 s no
    follower is more than 3 m from its target."""
    env = fleet_env.parallel_env("random", scenario_options={"n_followers": n})
    rec, _ = _episode(env, ExpertPolicy(env, "oracle"), seed=seed)
    assert rec.summary()["fleet"]["collision_free"]
    for row in rec.rows.values():
        assert np.asarray(row["err"])[200:].max() < 3.0


def test_resetting_copies_that_do_not_exist_names_them():
    venv = fleet_env.vector_env(2, "paper")
    expert = ExpertPolicy(venv)
    with pytest.raises(ValueError, match=r"copies must be integers in \[0, 2\), got \[7\]"):
        expert.reset(copies=[0, 7])
    obs, infos = venv.reset(seed=0)
    expert.reset(copies=[1])  # a valid subset still resets (and the policy still acts)
    assert expert.act(obs, infos).shape == (2, 2, 2)


def test_the_expert_past_its_resting_target_labels_braking_not_zero():
    """At rest with its target at rest 1 m behind, the law asks for a speed below 0: the expert's action
    is the rate toward it (a braking label), and its command is the stop that a = 0 gives."""
    env = fleet_env.parallel_env("paper")
    obs, infos = env.reset(seed=0)
    lay = env.observation_layout
    o = obs["follower_0"].copy()
    for name, value in (("e_x", -1.0), ("e_y", 0.0), ("sin_e_theta", 0.0), ("cos_e_theta", 1.0), ("target_speed", 0.0),
                        ("target_yaw_rate", 0.0), ("speed", 0.0), ("steering", 0.0)):
        o[lay[name]] = value
    a = ExpertPolicy(env).act({**obs, "follower_0": o}, infos)["follower_0"]
    assert a[0] < -0.5  # -K_x K_d = -0.5 m/s over the 0.3 m/s window, clipped to -1
    v, _ = env.action_map.commands(a, 0.0, 0.0)
    assert v == 0.0


def test_without_its_noise_filter_the_expert_acts_on_the_observation_as_received():
    """Under localisation noise, ``noise_filter=False`` gives, at every step, the action of the law on
    that step's observation alone: the same as the ideal link's expert (no estimator memory) acting on it,
    while the filtering expert's actions differ (its estimate carries the earlier steps' noise)."""
    env = fleet_env.parallel_env("paper", conditions={"localisation_position_std": 0.1}, max_steps=120)
    ideal = fleet_env.parallel_env("paper", max_steps=120)
    obs, infos = env.reset(seed=4)
    ideal.reset(seed=4)
    raw, filtered, memoryless = ExpertPolicy(env, noise_filter=False), ExpertPolicy(env), ExpertPolicy(ideal)
    gaps = []
    while env.agents:
        a = raw.act(obs, infos)
        for agent in env.agents:
            np.testing.assert_allclose(a[agent], memoryless.act({agent: obs[agent]}, {agent: infos[agent]})[agent], atol=1e-12)
        gaps.append(max(np.abs(filtered.act(obs, infos)[x] - a[x]).max() for x in env.agents))
        obs, _, _, _, infos = env.step(a)
    assert max(gaps) > 0.05  # the filter does change the actions under this noise


def test_the_noise_filter_option_is_checked():
    env = fleet_env.parallel_env("paper")
    with pytest.raises(ValueError, match="noise_filter must be True or False, got 'no'"):
        ExpertPolicy(env, noise_filter="no")
