"""A call that raises changes nothing: bad actions, bad seeds and bad copies are refused before any state
moves, and the AEC env follows PettingZoo's convention (live agents act, done agents step with None)
without ever getting stuck."""

import gymnasium
import numpy as np
import pytest

import fleet_env


def _snapshot(env):
    eng = env.engine
    return eng.step_count.copy(), eng.pose.copy(), eng.v.copy(), [r.bit_generator.state for r in eng.rngs]


def _same(a, b):
    for x, y in zip(a[:3], b[:3]):
        np.testing.assert_array_equal(x, y)
    assert a[3] == b[3]


@pytest.mark.parametrize("bad", [np.array([np.nan, 0.0]), np.zeros(3), "go", {"v": 1}, np.array([True, False])])
def test_a_bad_action_in_the_parallel_env_changes_nothing(bad):
    env = fleet_env.parallel_env("paper")
    env.reset(seed=0)
    good = {a: np.zeros(2, np.float32) for a in env.agents}
    env.step(good)
    before = _snapshot(env)
    with pytest.raises(ValueError, match="follower_1"):
        env.step(dict(good, follower_1=bad))
    _same(before, _snapshot(env))
    assert env.step_count == 1
    env.step(good)
    assert env.step_count == 2


def test_a_bad_batch_in_the_vector_env_changes_nothing():
    venv = fleet_env.vector_env(3, "paper")
    venv.reset(seed=0)
    actions = np.zeros((3, 2, 2), np.float32)
    venv.step(actions)
    before = _snapshot(venv)
    actions[2, 1, 0] = np.inf
    with pytest.raises(ValueError, match="copy 2, follower_1"):
        venv.step(actions)
    _same(before, _snapshot(venv))


def test_the_follower_env_refuses_a_bad_action_and_goes_on():
    env = gymnasium.make("fleet_env/Follower-v4")
    env.reset(seed=0)
    par = env.unwrapped.par
    before = _snapshot(par)
    with pytest.raises(ValueError, match="follower_0"):
        env.step(np.array([np.nan, 0.0], np.float32))
    _same(before, _snapshot(par))
    env.step(np.zeros(2, np.float32))
    assert par.step_count == 1


@pytest.mark.parametrize("seeds, message", [([7, -3], "the seed of copy 1"), ([7, True], "the seed of copy 1"), ([7, 1.5], "the seed of copy 1")])
def test_reset_copies_checks_every_seed_before_resetting_any(seeds, message):
    venv = fleet_env.vector_env(2, "random", scenario_options={"n_followers": 2}, max_steps=50)
    obs, _ = venv.reset(seed=0)
    venv.step(np.zeros((2, 2, 2)))
    before, episodes = _snapshot(venv), venv.episode.copy()
    with pytest.raises(ValueError, match=message):
        venv.reset_copies([0, 1], seeds)
    _same(before, _snapshot(venv))
    np.testing.assert_array_equal(venv.episode, episodes)


@pytest.mark.parametrize("copies", [[0, 2], [0, 0], [0, True]])
def test_reset_copies_checks_every_copy_before_resetting_any(copies):
    venv = fleet_env.vector_env(2, "paper")
    venv.reset(seed=0)
    venv.step(np.zeros((2, 2, 2)))
    before = _snapshot(venv)
    with pytest.raises(ValueError, match="copy|copies"):
        venv.reset_copies(copies)
    _same(before, _snapshot(venv))


@pytest.mark.parametrize("seed", [-3, True, 1.5, "0"])
def test_a_bad_reset_seed_is_refused_in_words_and_the_episode_goes_on(seed):
    env = fleet_env.parallel_env("paper")
    env.reset(seed=0)
    env.step({a: np.zeros(2) for a in env.agents})
    before = _snapshot(env)
    with pytest.raises(ValueError, match="seed must be None or an integer >= 0"):
        env.reset(seed=seed)
    _same(before, _snapshot(env))
    with pytest.raises(ValueError, match="seed"):
        fleet_env.vector_env(2, "paper").reset(seed=seed)


def test_aec_a_live_agent_given_none_is_refused_and_can_then_act():
    env = fleet_env.env("paper")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="follower_0 is live"):
        env.step(None)
    assert env.agent_selection == "follower_0"
    env.step(np.zeros(2, np.float32))
    env.step(np.zeros(2, np.float32))  # the cycle completes: the parallel env stepped once
    assert env.unwrapped.step_count == 1 and env.agent_selection == "follower_0"


def test_aec_a_done_agent_given_an_action_is_refused_and_then_steps_with_none():
    env = fleet_env.env("paper", max_steps=2)
    env.reset(seed=0)
    for _ in range(4):
        env.step(np.zeros(2, np.float32))
    assert all(env.truncations.values())
    with pytest.raises(ValueError, match="follower_0 is done .* step it with None"):
        env.step(np.zeros(2, np.float32))
    ended = []
    for agent in env.agent_iter():
        *_, term, trunc, _ = env.last()
        assert term or trunc
        ended.append(agent)
        env.step(None)
    assert ended == ["follower_0", "follower_1"] and env.agents == []
    env.reset(seed=1)  # and the env is as good as new
    env.step(np.zeros(2, np.float32))
    assert env.agent_selection == "follower_1"


def test_aec_a_bad_action_is_refused_before_it_is_buffered():
    env = fleet_env.env("paper")
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    with pytest.raises(ValueError, match="action for follower_1"):
        env.step(np.array([np.nan, 0.0]))
    env.step(np.zeros(2, np.float32))
    assert env.unwrapped.step_count == 1


def test_a_layout_that_fails_to_build_resets_no_copy():
    """A user's spec whose build() fails for some seed: reset_copies builds every layout before it changes any copy."""
    from fleet_env.scenarios import make_spec

    paper = make_spec("paper")

    class Picky:
        n_followers = 2
        seeded = True

        def build(self, rng):
            if rng.random() < 0.5:
                raise ValueError("no layout for this draw")
            return paper.build(rng)

    venv = fleet_env.vector_env(2, Picky(), max_steps=20)
    seeds = [s for s in range(50) if np.random.default_rng(s).random() >= 0.5][:3]  # (the generator numpy's seeding gives)
    bad = next(s for s in range(50) if s not in seeds and np.random.default_rng(s).random() < 0.5)
    venv.reset(seed=[seeds[0], seeds[1]])
    venv.step(np.zeros((2, 2, 2)))
    before = _snapshot(venv)
    with pytest.raises(ValueError, match="no layout for this draw"):
        venv.reset_copies([0, 1], [seeds[2], bad])
    _same(before, _snapshot(venv))


@pytest.mark.parametrize("change, field", [
    ({"leader_start": ("5", True, 0.0)}, "scenario.leader_start"), ({"leader_start": (1e300, 0.0, 0.0)}, "scenario.leader_start"),
    ({"vehicle": "x"}, "scenario.vehicle"), ({"follower_starts": ()}, "scenario.follower_starts"),
])
def test_a_user_built_scenario_is_checked_field_by_field(change, field):
    import dataclasses

    from fleet_env.scenarios import make_spec

    base = make_spec("paper").build(None)
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        dataclasses.replace(base, **change)


def test_a_route_too_long_to_record_is_refused_at_construction():
    import dataclasses

    from fleet_env.scenarios import NarrowZone, Waypoint, make_spec

    base = make_spec("paper").build(None)
    far = tuple(Waypoint(x, 0.0, 0.0, 1.0) for x in (1e5, -1e5, 1e5))
    with pytest.raises(ValueError, match="route must hold at most 1000 waypoints and be at most 200000 m"):
        dataclasses.replace(base, route=far)
    with pytest.raises(ValueError, match="zone.s_end must be >= zone.s_start"):
        NarrowZone(50.0, 10.0)
