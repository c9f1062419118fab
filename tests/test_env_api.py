"""The ParallelEnv against PettingZoo's and Gymnasium's checkers, determinism, spaces, bad input."""

import pickle
import warnings

import numpy as np
import pytest

import fleet_env

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test


def _random_actions(env, rng):
    return {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}


def test_parallel_api():
    parallel_api_test(fleet_env.parallel_env("paper", max_steps=200), num_cycles=300)


def test_aec_api():
    api_test(fleet_env.env("paper", max_steps=100), num_cycles=150)


def test_parallel_seed():
    parallel_seed_test(lambda: fleet_env.parallel_env("random", scenario_options={"n_followers": 3}, max_steps=50))


def _rollout(env, seed, steps, rng_seed):
    rng = np.random.default_rng(rng_seed)
    obs, infos = env.reset(seed=seed)
    trace = [(obs, infos)]
    for _ in range(steps):
        if not env.agents:
            obs, infos = env.reset()
            trace.append((obs, infos))
            continue
        out = env.step(_random_actions(env, rng))
        trace.append(out)
    return trace


def _assert_same(a, b, path="") -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _assert_same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), path
        for k, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{path}[{k}]")
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=path)
    else:
        assert a == b, path


@pytest.mark.parametrize("scenario, options", [("paper", {}), ("random", {"n_followers": 4})])
def test_determinism_over_hundreds_of_steps(scenario, options):
    """Two envs, same seed, 600 steps (crossing episode ends on the random one): exactly equal."""
    kwargs = {"scenario_options": options, "observation": {"lidar": {"noise_std": 0.05}}}
    if scenario == "random":
        kwargs["max_steps"] = 250
    a = _rollout(fleet_env.parallel_env(scenario, **kwargs), seed=7, steps=600, rng_seed=1)
    b = _rollout(fleet_env.parallel_env(scenario, **kwargs), seed=7, steps=600, rng_seed=1)
    _assert_same(a, b)
    c = _rollout(fleet_env.parallel_env(scenario, **kwargs), seed=8, steps=50, rng_seed=1)
    assert not np.array_equal(a[5][0]["follower_0"], c[5][0]["follower_0"])


@pytest.mark.parametrize("scenario, n", [("paper", 2), ("random", 1), ("random", 3), ("random", 6)])
def test_observations_in_space_and_finite_under_random_actions(scenario, n):
    opts = {} if scenario == "paper" else {"scenario_options": {"n_followers": n}}
    env = fleet_env.parallel_env(scenario, max_steps=300, **opts)
    rng = np.random.default_rng(0)
    for seed in range(2):
        obs, _ = env.reset(seed=seed)
        assert sorted(obs) == [f"follower_{i}" for i in range(n)]
        while env.agents:
            for a, o in obs.items():
                space = env.observation_space(a)
                assert o.dtype == np.float32 and o.shape == space.shape
                assert np.all(np.isfinite(o)) and space.contains(o), a
            obs, *_ = env.step(_random_actions(env, rng))


def test_observations_do_not_depend_on_render_mode():
    pytest.importorskip("pygame")
    a = fleet_env.parallel_env("paper", max_steps=60)
    b = fleet_env.parallel_env("paper", render_mode="rgb_array", max_steps=60)
    oa, _ = a.reset(seed=3)
    ob, _ = b.reset(seed=3)
    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    while a.agents:
        _assert_same(oa, ob)
        frame = b.render()
        assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
        oa, *_ = a.step(_random_actions(a, rng_a))
        ob, *_ = b.step(_random_actions(b, rng_b))
    pickle.loads(pickle.dumps(b))  # picklable after rendering
    b.close()


def test_layout_covers_the_observation():
    env = fleet_env.parallel_env("paper", observation={"k_nearest": 3, "lidar": {"n_beams": 10}})
    layout = env.observation_layout
    size = env.observation_space("follower_0").shape[0]
    covered = np.zeros(size, dtype=int)
    for sl in layout.values():
        covered[sl] += 1
    assert np.all(covered == 1)
    assert layout["lidar"].stop - layout["lidar"].start == 10
    assert layout["neighbours"].stop - layout["neighbours"].start == 12
    assert np.all(np.isfinite(env.observation_space("follower_0").low))


def test_rate_actions_change_the_command_within_the_actuator_window_and_infos():
    env = fleet_env.parallel_env("paper")
    env.reset(seed=0)
    act = {"follower_0": np.array([1.0, -1.0]), "follower_1": np.array([-1.0, 0.5])}
    p = env.params
    _, rewards, _, _, infos = env.step(act)  # from rest: a full window of 0.3 m/s and 0.1 rad, half of it
    np.testing.assert_allclose(infos["follower_0"]["command"], [0.3, -0.1])
    np.testing.assert_allclose(infos["follower_1"]["command"], [0.0, 0.05])
    for _ in range(9):
        _, rewards, _, _, infos = env.step(act)
    np.testing.assert_allclose(infos["follower_0"]["command"], [p.v_max, -p.gamma_max])  # (3 m/s and 1 rad: clipped)
    np.testing.assert_allclose(infos["follower_1"]["command"], [0.0, 0.5])
    _, rewards, _, _, infos = env.step({"follower_0": np.zeros(2), "follower_1": np.zeros(2)})  # a = 0 holds the command
    np.testing.assert_allclose(infos["follower_1"]["command"], [0.0, 0.5])
    info = infos["follower_0"]
    for key in ("target_pose", "target_velocity", "tracking_error", "nearest_vehicle_distance", "collision", "obstacle_ellipses"):
        assert key in info
    assert rewards["follower_0"] == pytest.approx(sum(info[f"reward_{k}"] for k in ("tracking", "precision", "heading", "smoothness", "collision")))
    assert info["obstacle_ellipses"].shape == (1, 5) and info["n_obstacles"] == 1
    assert all(not isinstance(v, dict) for v in info.values())  # one level: numbers and arrays


def test_absolute_actions_are_the_command_itself_then_the_actuator_limits():
    env = fleet_env.parallel_env("paper", action={"mode": "absolute"})
    env.reset(seed=0)
    act = {"follower_0": np.array([1.0, -1.0]), "follower_1": np.array([-1.0, 0.5])}
    p = env.params
    _, _, _, _, infos = env.step(act)  # from rest, within the actuator's rates
    np.testing.assert_allclose(infos["follower_0"]["command"], [0.3, -0.1])
    np.testing.assert_allclose(infos["follower_1"]["command"], [0.0, 0.1])
    for _ in range(9):
        _, _, _, _, infos = env.step(act)
    np.testing.assert_allclose(infos["follower_0"]["command"], [p.v_max, -p.gamma_max])
    np.testing.assert_allclose(infos["follower_1"]["command"], [0.0, 0.5 * p.gamma_max])


def test_action_mode_is_validated_at_construction():
    with pytest.raises(ValueError, match="action.mode"):
        fleet_env.parallel_env("paper", action={"mode": "velocity"})


def test_privileged_ellipses_are_the_scene_ellipses_in_each_followers_frame():
    """Back in the world frame (rotate by theta, add the rear axle) each ellipse is the scene's again (Omega
    modulo pi), as to_frames (one world) gives them."""
    from fleet_env.control.ellipses import scene_ellipses, to_frames

    env = fleet_env.parallel_env("random", scenario_options={"n_followers": 3})
    env.reset(seed=4)
    world = scene_ellipses(env.scenario.scene)
    assert len(world) >= 1
    rng = np.random.default_rng(0)
    for _ in range(20):
        _, _, _, _, infos = env.step(_random_actions(env, rng))
        frames = to_frames(world, env.world.pose[1:])
        for i, agent in enumerate(env.possible_agents):
            full = infos[agent]["obstacle_ellipses"]
            m = infos[agent]["n_obstacles"]
            assert m == len(world) and (full[m:] == 0).all() and len(full) == env.spec_.max_obstacles
            ell = full[:m]
            np.testing.assert_allclose(ell, frames[i], rtol=0, atol=1e-12)
            x, y, th = env.world.pose[i + 1]
            c, s = np.cos(th), np.sin(th)
            back_x, back_y = x + c * ell[:, 0] - s * ell[:, 1], y + s * ell[:, 0] + c * ell[:, 1]
            np.testing.assert_allclose(np.column_stack([back_x, back_y]), world[:, :2], atol=1e-9)
            np.testing.assert_array_equal(ell[:, 2:4], world[:, 2:4])
            d_omega = (ell[:, 4] + th - world[:, 4] + np.pi / 2) % np.pi - np.pi / 2
            np.testing.assert_allclose(d_omega, 0.0, atol=1e-9)
            assert np.all((-np.pi / 2 <= ell[:, 4]) & (ell[:, 4] < np.pi / 2))
        if not env.agents:
            break


def _drive_follower_0_into_the_leader(env):
    """follower_0 (right, at y = -3) at full speed, steering a little left, runs into the leader's back;
    follower_1 stands still. Returns the step outputs of the first step with a contact."""
    for k in range(200):
        out = env.step({"follower_0": np.array([1.0, 0.1]), "follower_1": np.array([-1.0, 0.0])})
        if any(i["collision"] for i in out[4].values()):
            return out
    raise AssertionError("no contact within 200 steps")


def test_a_collision_terminates_the_colliders_and_truncates_the_others():
    env = fleet_env.parallel_env("paper", max_steps=300)
    env.reset(seed=0)
    _, rewards, terms, truncs, infos = _drive_follower_0_into_the_leader(env)
    assert infos["follower_0"]["collision"] and not infos["follower_1"]["collision"]
    assert terms == {"follower_0": True, "follower_1": False}
    assert truncs == {"follower_0": False, "follower_1": True}  # cut short by another vehicle's contact
    assert not env.agents  # the episode ends for the whole fleet on that step
    assert rewards["follower_0"] < -5 <= 0 <= rewards["follower_1"]  # only the collider pays


def test_a_leader_contact_truncates_every_follower(monkeypatch):
    """The leader is part of the environment: its contact cuts every follower's episode short."""
    from fleet_env.world import Contact, StepResult

    env = fleet_env.parallel_env("paper", max_steps=300)
    env.reset(seed=0)
    home = env.world.home  # (the world's Space: the engine moves every world through its Space)
    real = home.move

    def leader_hits_the_box(pose, v, g):
        res = real(pose, v, g).get(0, StepResult([], np.zeros(3, dtype=bool)))
        return {0: StepResult([Contact("obstacle", 0, 0, (0.0, 0.0))], res.held)}

    monkeypatch.setattr(home, "move", leader_hits_the_box)
    _, rewards, terms, truncs, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert not any(terms.values()) and all(truncs.values()) and not env.agents
    assert all(not i["collision"] for i in infos.values()) and all(r >= 0 for r in rewards.values())


def test_collision_can_be_told_not_to_end_the_episode():
    env = fleet_env.parallel_env("paper", termination={"end_on_collision": False}, max_steps=300)
    env.reset(seed=0)
    _, rewards, terms, truncs, _ = _drive_follower_0_into_the_leader(env)
    assert not any(terms.values()) and not any(truncs.values()) and env.agents
    assert rewards["follower_0"] < -5


def test_rewards_are_never_negative_without_a_contact():
    """The reward-sign property: over many layouts and random actions every contact-free step earns >= 0
    and every contact step earns < 0, so no policy gains by ending an episode early."""
    rng = np.random.default_rng(11)
    free = contact = 0
    for seed in range(12):
        env = fleet_env.parallel_env("random", scenario_options={"n_followers": 1 + seed % 6}, max_steps=150,
                                     termination={"end_on_collision": False})
        env.reset(seed=seed)
        while env.agents:
            _, rewards, _, _, infos = env.step(_random_actions(env, rng))
            for a, r in rewards.items():
                if infos[a]["collision"]:
                    contact += 1
                    assert r < 0, (seed, a, infos[a])
                else:
                    free += 1
                    assert 0.0 <= r <= 2.3 + 1e-12, (seed, a, infos[a])
    assert free > 1000 and contact > 10  # both kinds of step were seen


def test_truncation_at_the_horizon():
    env = fleet_env.parallel_env("paper", max_steps=5)
    env.reset(seed=0)
    for k in range(5):
        _, _, terms, truncs, _ = env.step({a: np.zeros(2) for a in env.agents})
    assert all(truncs.values()) and not any(terms.values())
    assert env.agents == []


@pytest.mark.parametrize(
    "actions, match",
    [
        ({"follower_0": [np.nan, 0.0], "follower_1": [0.0, 0.0]}, "follower_0 is not finite"),
        ({"follower_0": [0.0, 0.0], "follower_1": [np.inf, 0.0]}, "follower_1 is not finite"),
        ({"follower_0": [0.0, 0.0, 0.0], "follower_1": [0.0, 0.0]}, r"follower_0 must have shape \(2,\)"),
        ({"follower_0": [0.0, 0.0], "follower_1": [0.0, 0.0], "follower_7": [0.0, 0.0]}, "unknown or inactive agent.*follower_7"),
        ({"follower_0": [0.0, 0.0]}, r"missing actions for agent\(s\) \['follower_1'\]"),
        ([0.0, 0.0], "must be a dict"),
    ],
)
def test_bad_actions_are_clear_errors(actions, match):
    env = fleet_env.parallel_env("paper")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(actions)


def test_step_after_the_end_and_before_reset():
    env = fleet_env.parallel_env("paper", max_steps=1)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset(seed=0)
    env.step({a: np.zeros(2) for a in env.agents})
    with pytest.raises(RuntimeError, match="ended episode"):
        env.step({"follower_0": np.zeros(2), "follower_1": np.zeros(2)})


def test_unknown_agent_for_spaces():
    env = fleet_env.parallel_env("paper")
    with pytest.raises(ValueError, match="unknown agent 'leader'"):
        env.observation_space("leader")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"reward": {"w_trackin": 1.0}}, r"unknown config key 'reward.w_trackin'; valid keys: \['collision_penalty'"),
        ({"observation": {"lidar": {"beams": 3}}}, "observation.lidar.beams"),
        ({"scenario_options": {"n_followers": 3}}, "exactly 2 followers"),
        ({"reward": {"w_tracking": -1.0}}, "reward.w_tracking"),
        ({"max_steps": 0}, "max_steps"),
        ({"observation": {"preview_times": [3.0, 1.0]}}, "observation.preview_times"),
        ({"control": {"limit_cycle": {"release_steps": 0}}}, "limit_cycle.release_steps"),
    ],
)
def test_bad_config_is_a_clear_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        fleet_env.parallel_env("paper", **kwargs)


def test_unknown_keywords_are_a_type_error_as_in_python():
    """TorchRL's GymEnv passes ``frameskip`` and relies on a TypeError for an unknown keyword."""
    for make in (fleet_env.parallel_env, fleet_env.env, lambda **kw: fleet_env.vector_env(2, **kw)):
        with pytest.raises(TypeError, match="unexpected keyword argument 'frameskip'.*max_cycles"):
            make(frameskip=4)
    with pytest.raises(TypeError, match="'rewards'"):
        fleet_env.parallel_env("paper", rewards={})


def test_max_cycles_is_pettingzoos_name_for_max_steps():
    from pettingzoo.test import max_cycles_test

    max_cycles_test(fleet_env)
    env = fleet_env.parallel_env("paper", max_cycles=7)
    env.reset(seed=0)
    assert env.max_steps == 7
    with pytest.raises(ValueError, match="disagree"):
        fleet_env.parallel_env("paper", max_cycles=7, max_steps=8)


@pytest.mark.parametrize(
    "options, match",
    [
        ({"lane_obstacles": -1}, "scenario_options.lane_obstacles"),
        ({"narrow": "no"}, "scenario_options.narrow"),
        ({"leg_lengths": (30.0, 20.0)}, "leg_lengths"),
        ({"straight_probability": 1.5}, "straight_probability"),
    ],
)
def test_bad_random_options_are_clear_errors(options, match):
    with pytest.raises(ValueError, match=match):
        fleet_env.parallel_env("random", scenario_options=options)


def test_unknown_scenario_and_render_mode():
    with pytest.raises(ValueError, match=r"unknown scenario 'papr'; valid scenarios: \[.*'paper', 'random'.*\]"):
        fleet_env.parallel_env("papr")
    with pytest.raises(ValueError, match="render_mode"):
        fleet_env.parallel_env("paper", render_mode="ascii")


def test_recursive_override_keeps_the_other_fields():
    env = fleet_env.parallel_env("paper", observation={"lidar": {"n_beams": 8}})
    lid = env.config.observation.lidar
    assert lid.n_beams == 8 and lid.max_range == 10.0 and env.config.observation.k_nearest == 6


def test_random_matrix_table_is_certified_and_reproducible():
    """The shipped table of designed matrices: every entry safe for d_T_min (leader included), and a
    few regenerated by design() match it exactly (design is deterministic)."""
    from fleet_env import formation as fm
    from fleet_env.scenarios import precompute
    from fleet_env.scenarios import random as rnd

    table = rnd._table()
    assert sorted(table) == sorted(precompute.keys())
    for key, entry in table.items():
        shape, n, spacing, lateral, side = key.split("|")
        F, narrow = rnd.formation_params(shape, int(n), float(spacing), float(lateral), side)
        assert entry is not None
        for A, a, b in ((entry[0], F, narrow), (entry[1], narrow, F)):
            cert = fm.certify(np.asarray(A), a, b, rnd._D_MIN)
            assert cert.safe and cert.max_rate == pytest.approx(rnd._MAX_RATE, rel=1e-6), key
    for key in ("triangle|2|5|2.5|-", "diamond|3|6|3|-", "echelon|4|5|3|left"):
        _, regenerated = precompute._one(key)
        np.testing.assert_array_equal(np.asarray(regenerated[0]), np.asarray(table[key][0]))


def test_scenario_validation_names_the_problem():
    from fleet_env import formation as fm
    from fleet_env.scenarios import Scenario, Waypoint
    from fleet_env.vehicle import VehicleParams
    from fleet_env.world import Scene

    base = dict(
        name="t", vehicle=VehicleParams(), scene=Scene(), leader_start=(0, 0, 0),
        follower_starts=((-6, -3, 0), (-6, 3, 0)), formations={"tri": fm.PAPER_TRIANGLE, "line": fm.PAPER_LINE},
        nominal="tri", narrow="line", matrices={}, route=(Waypoint(50, 0, 0, 0.0),),
    )
    assert Scenario(**base).matrices[("tri", "line")].shape == (2, 2)  # designed when not given
    with pytest.raises(ValueError, match="scenario.lookahead"):
        Scenario(**{**base, "lookahead": -1.0})
    with pytest.raises(ValueError, match="narrow formation 'column'"):
        Scenario(**{**base, "narrow": "column"})
    with pytest.raises(ValueError, match="formation 'wide' is infeasible for the vehicle limits"):
        Scenario(**{**base, "formations": {**base["formations"], "wide": [[-5.0, -40.0], [-5.0, 40.0]]}})
    with pytest.raises(ValueError, match="formation 'close' is infeasible: targets"):
        Scenario(**{**base, "formations": {**base["formations"], "close": [[-5.0, -0.5], [-5.0, 0.5]]}})
    with pytest.raises(fm.InfeasibleReconfiguration, match=r"\(0, 1\)"):
        Scenario(**{**base, "formations": {"tri": fm.PAPER_TRIANGLE, "line": fm.PAPER_TRIANGLE[::-1]}})
    with pytest.raises(ValueError, match="brings targets"):
        Scenario(**{**base, "matrices": {("tri", "line"): [[-1.73, -2.754], [2.754, -0.398]]}})  # closest 1.05 m


def test_formation_infeasible_for_the_vehicle_limits_is_a_clear_error():
    with pytest.raises(ValueError, match="formation 'triangle' is infeasible for the vehicle limits"):
        fleet_env.parallel_env("paper", scenario_options={"triangle": [[-5.0, -40.0], [-5.0, 40.0]]})
    with pytest.raises(ValueError, match="formation 'line' is infeasible: targets"):
        fleet_env.parallel_env("paper", scenario_options={"line": [[-5.0, 0.0], [-6.0, 0.0]]})
    with pytest.raises(ValueError, match=r"scenario_options.triangle must be a tuple of 2 items.*got \[\[-5.0, nan\]"):
        fleet_env.parallel_env("paper", scenario_options={"triangle": [[-5.0, float("nan")], [-5.0, 3.0]]})
    env = fleet_env.parallel_env("paper", scenario_options={"triangle": [[-6.0, -2.5], [-6.0, 2.5]]})
    assert env.scenario.matrices[("triangle", "line")] is not None  # designed for the new pair


def test_reward_terms_follow_their_formulas():
    """Each term from the infos it is defined by: the proximity p from tracking_error, the precision
    exp(-d / precision_scale), heading from the observed cos e_theta, smoothness from this and the previous
    step's applied commands against the actuator window (0.3 m/s, 0.1 rad)."""
    env = fleet_env.parallel_env("paper", reward={"w_smoothness": 0.7, "w_heading": 0.3, "tracking_clip": 3.0,
                                                  "w_precision": 0.6, "precision_scale": 0.4})
    obs, infos = env.reset(seed=2)
    rc = env.config.reward
    cos_i = env.observation_layout["cos_e_theta"]
    rng = np.random.default_rng(3)
    prev = {a: np.zeros(2) for a in env.agents}  # the vehicles start at rest
    seen_near = seen_jerk = False
    for _ in range(30):
        obs, rewards, _, _, infos = env.step(_random_actions(env, rng))
        for a in env.possible_agents:
            info = infos[a]
            terms = {k: info[f"reward_{k}"] for k in ("tracking", "precision", "heading", "smoothness", "collision")}
            d = info["tracking_error"]
            near = 1.0 - min(d, rc.tracking_clip) / rc.tracking_clip
            seen_near |= near > 0.1
            assert terms["tracking"] == pytest.approx(rc.w_tracking * near)
            assert terms["precision"] == pytest.approx(0.6 * np.exp(-d / 0.4))
            assert terms["heading"] == pytest.approx(rc.w_heading * near * (1.0 + float(obs[a][cos_i][0])) / 2, abs=1e-6)
            dv, dg = (info["command"] - prev[a]) / [0.3, 0.1]
            jerk = (dv * dv + dg * dg) / 2
            seen_jerk |= 0.2 < jerk < 0.9
            assert terms["smoothness"] == pytest.approx(rc.w_smoothness * near * (1.0 - jerk))
            assert terms["collision"] == (-rc.collision_penalty if info["collision"] else 0.0)
            assert rewards[a] == pytest.approx(sum(terms.values()))
            prev[a] = info["command"].copy()
        if not env.agents:
            break
    assert seen_near and seen_jerk  # the shaped terms were not all zero, nor the jerk all 0 or 1


def test_tracking_clip_must_be_positive():
    with pytest.raises(ValueError, match=r"reward.tracking_clip must be a number in \[0.001, 1000\] \[m\], got 0.0"):
        fleet_env.parallel_env("paper", reward={"tracking_clip": 0.0})


def test_an_env_pickled_mid_episode_carries_on_identically():
    """A copy made by pickling in the middle of an episode (lidar work buffers, trajectory buffer, SFR and
    RNG state included) steps exactly like the original."""
    env = fleet_env.parallel_env("paper", conditions={"packet_loss": 0.2}, observation={"lidar": {"noise_std": 0.05}})
    env.reset(seed=5)
    rng = np.random.default_rng(6)
    for _ in range(100):
        env.step({a: np.array([0.6, 0.0], dtype=np.float32) for a in env.agents})
    copy = pickle.loads(pickle.dumps(env))
    for _ in range(200):
        actions = _random_actions(env, rng)
        a = env.step(actions)
        b = copy.step(actions)
        for agent in a[0]:
            np.testing.assert_array_equal(a[0][agent], b[0][agent])
            assert a[1][agent] == b[1][agent]
        if not env.agents:
            break


def test_the_aec_env_stays_usable_after_a_rejected_action():
    env = fleet_env.env("paper", max_steps=20)
    env.reset(seed=0)
    for bad in ("0.5", "ab", {"a": 1}, object(), np.array([1 + 1j, 0]), np.array([True, False]), [np.nan, 0.0], np.zeros(3)):
        agent = env.agent_selection
        with pytest.raises(ValueError, match=agent):
            env.step(bad)
        assert env.agent_selection == agent
    steps = 0
    for agent in env.agent_iter(max_iter=40):
        _, _, term, trunc, _ = env.last()
        env.step(None if term or trunc else np.zeros(2, dtype=np.float32))
        steps += 1
    assert steps == 40


@pytest.mark.parametrize("bad", ["0.5", "ab", {"x": 1}, object(), np.array([1j, 0]), np.array([True, False]), None])
def test_bad_action_types_name_the_agent_and_leave_the_env_usable(bad):
    env = fleet_env.parallel_env("paper")
    env.reset(seed=0)
    actions = {a: np.zeros(2) for a in env.agents}
    actions["follower_1"] = bad
    with pytest.raises(ValueError, match="follower_1"):
        env.step(actions)
    env.step({a: np.zeros(2) for a in env.agents})


@pytest.mark.parametrize(
    "scenario, kwargs, match",
    [
        ("paper", {"reward": 5}, "'reward' must be a dict"),
        ("paper", {"conditions": "ideal"}, "'conditions' must be a dict"),
        ("paper", {"termination": True}, "'termination' must be a dict"),
        ("paper", {"termination": {"end_on_collision": "False"}}, "end_on_collision must be True or False"),
        ("paper", {"max_steps": True}, "max_steps must be an integer"),
        ("paper", {"max_steps": 2.5}, "max_steps must be an integer"),
        ("random", {"scenario_options": {"leader_speed": 0}}, "leader_speed"),
        ("random", {"scenario_options": {"field_obstacles": 1.5}}, "field_obstacles"),
        ("random", {"scenario_options": {"route_obstacles": -1}}, "route_obstacles"),
        ("random", {"scenario_options": {"horizon": 0}}, "horizon"),
        ("random", {"scenario_options": {"n_followers": True}}, "n_followers"),
    ],
)
def test_bad_configuration_fails_at_construction_naming_the_key(scenario, kwargs, match):
    with pytest.raises(ValueError, match=match):
        fleet_env.parallel_env(scenario, **kwargs)


def test_numpy_integers_are_accepted_like_ints():
    env = fleet_env.parallel_env("random", max_steps=np.int64(30), scenario_options={"n_followers": np.int32(2), "field_obstacles": np.int64(3)},
                                 conditions={"latency_steps": np.int64(1)}, observation={"k_nearest": np.int16(1)})
    env.reset(seed=0)
    assert env.max_steps == 30 and env.n_followers == 2 and type(env.config.max_steps) is int


def test_seeding_one_agents_space_leaves_the_others_alone():
    one, two = fleet_env.parallel_env("paper"), fleet_env.parallel_env("paper")
    for env in (one, two):
        env.action_space("follower_1").seed(7)
    one.action_space("follower_0").seed(1)  # only in the first env
    assert one.action_space("follower_1").sample().tolist() == two.action_space("follower_1").sample().tolist()
    assert one.observation_space("follower_0") is not one.observation_space("follower_1")


def test_the_global_state_is_bounded_and_says_what_its_layout_says():
    env = fleet_env.parallel_env("random", scenario_options={"n_followers": 3})
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    L = env.state_layout
    assert env.state_space.shape == (6 + 14 * 3,) and np.isfinite(env.state_space.low).all()
    for _ in range(30):
        if not env.agents:
            break
        env.step(_random_actions(env, rng))
        s = env.state()
        assert env.state_space.contains(s)
        # follower 1's position in the leader's frame, from the world's poses
        (xL, yL, thL), (x, y, _) = env.world.pose[0], env.world.pose[2]
        c, si = np.cos(thL), np.sin(thL)
        np.testing.assert_allclose(s[L["follower_position"]][2:4], [c * (x - xL) + si * (y - yL), -si * (x - xL) + c * (y - yL)], atol=1e-4)
        np.testing.assert_allclose(s[L["formation"]].reshape(-1, 2), env.leader.formation, atol=1e-5)
    aec = fleet_env.env("paper")
    aec.reset(seed=0)
    assert aec.state().shape == aec.state_space.shape == (34,)
    venv = fleet_env.vector_env(2, "paper")
    venv.reset(seed=0)
    np.testing.assert_array_equal(venv.state()[0], _state_after_reset())


def _state_after_reset():
    env = fleet_env.parallel_env("paper")
    env.reset(seed=0)
    return env.state()


def test_the_inverse_of_a_speed_below_zero_is_a_braking_action_with_the_same_command():
    env = fleet_env.parallel_env("paper")
    amap, dv = env.action_map, env.action_map.dv
    a = amap.actions(np.array([-0.1, -1.0, 0.0]), np.zeros(3), np.array([0.0, 0.2, 0.2]), np.zeros(3))
    np.testing.assert_allclose(a[:, 0], [-0.1 / dv, -1.0, -0.2 / dv], rtol=1e-6)  # the rate toward it, within the box
    v, _ = amap.commands(a, np.array([0.0, 0.2, 0.2]), np.zeros(3))
    np.testing.assert_allclose(v, [0.0, 0.0, 0.0], atol=1e-7)  # the floor at 0: the stop (to float32 rounding of a = -v_prev / dv)
