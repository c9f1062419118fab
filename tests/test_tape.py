"""The leader's tape (fleet_env.tape): a one-copy engine on a fixed layout replays its leader exactly."""

import copy
import pickle

import numpy as np
import pytest

import fleet_env


def _run(env, rng_seed: int, episodes: int, peek_every: int = 0):
    """Every step's observations, rewards, ends and infos over ``episodes`` episodes of random actions
    (followers' actions from their own generator), and per episode whether the leader left the tape."""
    rng = np.random.default_rng(rng_seed)
    out, left = [], []
    for ep in range(episodes):
        obs, infos = env.reset(seed=ep)
        out.append((obs, infos))
        while env.agents:
            actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
            out.append(env.step(actions))
            if peek_every and env.engine.step_count[0] % peek_every == 0 and env.agents:
                out.append((env.leader.formation_name, len(env.leader.events), env.leader.buffer.s_head))
        out.append(([dict(e) for e in env.leader.events], env.leader.buffer.s_head, env.leader.formation_name))
        left.append(env.engine.tape is not None and not env.engine._pristine)
    return out, left


def _equal(a, b) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _equal(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _equal(x, y)
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
    else:
        assert a == b


@pytest.mark.parametrize("peek_every", [0, 37])
def test_a_taped_leader_gives_exactly_the_live_run_with_contacts_that_hold_it(peek_every):
    kw = dict(termination={"end_on_collision": False}, max_steps=160, action={"mode": "absolute"})  # (random commands: contacts)
    taped, live = fleet_env.parallel_env("paper", **kw), fleet_env.parallel_env("paper", **kw)
    live.engine.tape = None
    a, left = _run(taped, 3, 8, peek_every)
    b, _ = _run(live, 3, 8, peek_every)
    _equal(a, b)
    assert taped.engine.tape.n == 160  # the tape holds the whole horizon
    assert any(left) and not all(left)  # some episodes' leaders were held (left the tape), others were not


def test_the_tape_plays_on_a_later_episode_and_a_pickled_env_goes_on_alike():
    env = fleet_env.parallel_env("paper", max_steps=80, termination={"end_on_collision": False})
    zero = {a: np.zeros(2, dtype=np.float32) for a in env.possible_agents}  # the followers stand still
    env.reset(seed=0)
    while env.agents:
        env.step(zero)
    env.reset(seed=0)
    for _ in range(30):
        env.step(zero)
    assert env.engine._stale and env.engine._pristine  # playing the tape: the live leader is behind it
    twin = pickle.loads(pickle.dumps(env))
    for _ in range(50):
        _equal(env.step(zero), twin.step(zero))
    _equal(env.leader.events, twin.leader.events)
    assert not env.engine._stale  # (reading the events rebuilt the live leader)


def test_a_random_layout_and_a_vector_env_have_no_tape():
    assert fleet_env.parallel_env("random").engine.tape is None
    assert fleet_env.vector_env(2, "paper").engine.tape is None


def test_every_leader_array_others_read_is_on_the_tape():
    """While the tape plays, the live Leaders' arrays must still read as the live run's: every per-copy array
    is either on the tape (fleet_env.tape.LEADER_FIELDS), fixed for the episode, or internal to the live
    leader (rebuilt by sync_leader before it is used). A new per-step array fails here until it is sorted."""
    from fleet_env.tape import LEADER_FIELDS

    internal = {"at_narrow"}  # read only by the live leader's own steps
    kw = dict(termination={"end_on_collision": False})
    taped, live = fleet_env.parallel_env("paper", **kw), fleet_env.parallel_env("paper", **kw)
    live.engine.tape = None
    still = {a: np.array([-1.0, 0.0], dtype=np.float32) for a in taped.possible_agents}  # the followers stand still
    taped.reset(seed=0)
    while taped.agents:  # a first episode records the tape
        taped.step(still)
    taped.reset(seed=0)
    live.reset(seed=0)
    changed, first = set(), None
    while taped.agents:  # the second plays it (then, past the route's end, runs its leader live)
        got, want = taped.step(still)[0], live.step(still)[0]
        assert all(np.array_equal(got[k], want[k]) for k in want)
        if taped.engine.step_count[0] % 50 == 0 and taped.engine.step_count[0] <= taped.engine.tape.n:  # (the recorded part)
            assert taped.engine._stale  # (playing: the live leader is behind)
            a, b = vars(taped.engine.leaders), vars(live.engine.leaders)
            arrays = {k for k, v in a.items() if isinstance(v, np.ndarray)}
            assert set(LEADER_FIELDS) <= arrays
            for k in sorted(arrays - internal):
                assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f"), k
            first = first or {k: a[k].copy() for k in LEADER_FIELDS}
            changed |= {k for k in LEADER_FIELDS if not np.array_equal(a[k], first[k])}
    assert taped.engine.step_count[0] == taped.max_steps
    assert taped.engine.tape.complete and taped.engine.tape.n < taped.max_steps  # (recorded up to the route's end)
    assert {"waypoint", "segment", "progress", "F", "reconfiguring"} <= changed  # (the check had something to see)


def _played(steps: int = 40):
    """A paper env whose second episode has played ``steps`` steps of the tape (followers standing still)."""
    env = fleet_env.parallel_env("paper", max_steps=120, termination={"end_on_collision": False})
    still = {a: np.array([-1.0, 0.0], dtype=np.float32) for a in env.possible_agents}
    env.reset(seed=0)
    while env.agents:
        env.step(still)
    env.reset(seed=0)
    for _ in range(steps):
        env.step(still)
    assert env.engine._stale
    return env, still


def test_the_tape_turned_off_while_it_plays_leaves_the_env_exact_and_usable():
    env, still = _played()
    live, _ = _played()
    live.engine.tape = None  # (brings its live leader up to date, then runs live)
    env.engine.tape = None
    for _ in range(30):
        _equal(env.step(still), live.step(still))
    _equal(env.leader.events, live.leader.events)
    _equal(env.reset(seed=1), live.reset(seed=1))
    _equal(env.step(still), live.step(still))
    with pytest.raises(ValueError, match="LeaderTape or None"):
        env.engine.tape = "on"


def test_a_copy_made_through_the_leader_first_goes_on_exactly():
    env, still = _played()
    leader_first = copy.deepcopy((env.leader, env))[1]
    pickled = pickle.loads(pickle.dumps((env.leader.buffer, env)))[1]
    for _ in range(60):
        out = env.step(still)
        _equal(out, leader_first.step(still))
        _equal(out, pickled.step(still))
    _equal(env.leader.events, leader_first.leader.events)


def test_the_rebuilt_leader_keeps_the_envs_scenario_and_an_envs_leader_is_not_stepped_by_hand():
    env, _ = _played()
    assert env.leader.events is not None and not env.engine._stale  # (rebuilt)
    assert env.leader.sc is env.scenario
    with pytest.raises(RuntimeError, match="the batch steps it"):
        env.leader.command(env.world.pose[0])
