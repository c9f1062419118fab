"""fleet_env.vector_env: copy k seeded s + k is parallel_env seeded s + k, auto-reset, bad input, pickling,
determinism across processes."""

import pickle
import subprocess
import sys

import numpy as np
import pytest

import fleet_env

RANDOM3 = {"scenario_options": {"n_followers": 3}}


def _actions(rng, K, N):
    return rng.uniform(-1.2, 1.2, (K, N, 2)).astype(np.float32)


def _single_infos(env, infos):
    """The single env's per-agent infos as arrays (agents stacked), in the vector env's names."""
    a = env.possible_agents
    return {
        "target_pose": np.stack([infos[x]["target_pose"] for x in a]),
        "tracking_error": np.array([infos[x]["tracking_error"] for x in a]),
        "command": np.stack([infos[x]["command"] for x in a]),
        "collision": np.array([infos[x]["collision"] for x in a]),
        "formation": infos[a[0]]["formation"],
        "leader_pose": infos[a[0]]["leader_pose"],
        "obstacle_ellipses": np.stack([infos[x]["obstacle_ellipses"] for x in a]),
    }


@pytest.mark.parametrize("scenario, overrides", [("paper", {"max_steps": 60}), ("random", dict(RANDOM3, max_steps=60))])
def test_copy_k_is_the_single_env_seeded_seed_plus_k_across_auto_resets(scenario, overrides):
    K, steps, seed = 4, 150, 40
    venv = fleet_env.vector_env(K, scenario, **overrides)
    singles = [fleet_env.parallel_env(scenario, **overrides) for _ in range(K)]
    obs, infos = venv.reset(seed=seed)
    single = [e.reset(seed=seed + k) for k, e in enumerate(singles)]
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(steps):
        for k, (o, i) in enumerate(single):
            np.testing.assert_array_equal(obs[k], np.stack([o[a] for a in singles[k].possible_agents]))
            for key, want in _single_infos(singles[k], i).items():
                np.testing.assert_array_equal(infos[key][k], want, err_msg=key)
        acts = _actions(rng, K, venv.n_followers)
        obs, rew, term, trunc, infos = venv.step(acts)
        for k, e in enumerate(singles):
            o, r, t, tr, i = e.step({a: acts[k, j] for j, a in enumerate(e.possible_agents)})
            np.testing.assert_array_equal(rew[k], [r[a] for a in e.possible_agents])
            np.testing.assert_array_equal(term[k], [t[a] for a in e.possible_agents])
            np.testing.assert_array_equal(trunc[k], [tr[a] for a in e.possible_agents])
            if not e.agents:  # the vector env reset this copy in the same step: its final obs is the ended one
                ends += 1
                assert infos["_final_obs"][k]
                np.testing.assert_array_equal(infos["final_obs"][k], np.stack([o[a] for a in e.possible_agents]))
                np.testing.assert_array_equal(infos["final_info"]["tracking_error"][k], [i[a]["tracking_error"] for a in e.possible_agents])
                o, i = e.reset()
            single[k] = (o, i)
    assert ends >= K  # every copy went through at least one auto-reset


def test_bad_actions_name_the_copy_and_agent_and_leave_the_env_usable():
    venv = fleet_env.vector_env(3, "paper")
    venv.reset(seed=0)
    good = np.zeros((3, 2, 2))
    bad = good.copy()
    bad[2, 1, 0] = np.nan
    with pytest.raises(ValueError, match="copy 2, follower_1"):
        venv.step(bad)
    with pytest.raises(ValueError, match=r"shape \(3, 2, 2\)"):
        venv.step(np.zeros((3, 2)))
    for wrong in ("0.5", np.zeros((3, 2, 2), dtype=complex), np.zeros((3, 2, 2), dtype=bool), {"follower_0": 0}):
        with pytest.raises(ValueError, match="real numbers"):
            venv.step(wrong)
    obs, *_ = venv.step(good)
    assert obs.shape == (3, 2, venv.single_observation_space.shape[0])


def test_step_before_reset_and_bad_seeds_are_clear_errors():
    venv = fleet_env.vector_env(2, "paper")
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="num_envs"):
        fleet_env.vector_env(0)


def test_without_autoreset_ended_copies_stay_done_until_reset_copies():
    venv = fleet_env.vector_env(2, "paper", autoreset=False, max_steps=3)
    with pytest.raises(RuntimeError, match=r"copies \[0, 1\]"):
        venv.step(np.zeros((2, 2, 2)))
    venv.reset(seed=1)
    for _ in range(3):
        _, _, _, trunc, infos = venv.step(np.zeros((2, 2, 2)))
    assert trunc.all() and venv.done.all() and "final_obs" not in infos
    venv.step(np.zeros((2, 2, 2)))  # stepped on; still done
    assert venv.done.all()
    obs, infos = venv.reset_copies([0, 1], [5, 6])
    single = fleet_env.parallel_env("paper", max_steps=3)
    o, _ = single.reset(seed=6)
    np.testing.assert_array_equal(obs[1], np.stack([o[a] for a in single.possible_agents]))
    assert (infos["step"] == 0).all()


def test_a_pickled_vector_env_goes_on_exactly_as_the_original():
    venv = fleet_env.vector_env(3, "random", **RANDOM3)
    venv.reset(seed=3)
    rng = np.random.default_rng(1)
    for _ in range(20):
        venv.step(_actions(rng, 3, 3))
    twin = pickle.loads(pickle.dumps(venv))
    for _ in range(40):
        a = _actions(rng, 3, 3)
        x, y = venv.step(a), twin.step(a)
        for u, w in zip(x[:4], y[:4]):
            np.testing.assert_array_equal(u, w)


_SCRIPT = """
import hashlib, numpy as np, fleet_env
venv = fleet_env.vector_env(4, "random", scenario_options={"n_followers": 3})
obs, _ = venv.reset(seed=11)
rng = np.random.default_rng(2)
h = hashlib.sha256(obs.tobytes())
for _ in range(60):
    obs, r, t, tr, _ = venv.step(rng.uniform(-1, 1, (4, 3, 2)))
    h.update(obs.tobytes()); h.update(r.tobytes()); h.update(t.tobytes()); h.update(tr.tobytes())
print(h.hexdigest())
"""


def test_the_same_seed_gives_the_same_run_in_other_processes():
    runs = {subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True, check=True).stdout for _ in range(2)}
    assert len(runs) == 1


def test_copies_that_end_at_different_steps_reset_on_their_own():
    """Copy 1 drives follower_1 into follower_0 and ends early; copy 0 goes on: the partial auto-reset
    leaves copy 0's rows alone and gives copy 1 the single env's next episode."""
    venv = fleet_env.vector_env(2, "paper", max_steps=300)
    singles = [fleet_env.parallel_env("paper", max_steps=300) for _ in range(2)]
    obs, _ = venv.reset(seed=5)
    for k, e in enumerate(singles):
        e.reset(seed=5 + k)
    crash = np.array([[-1.0, 0.0], [1.0, -1.0]])
    ended_at = None
    for t in range(120):
        acts = np.stack([np.zeros((2, 2)), crash])
        obs, rew, term, trunc, infos = venv.step(acts)
        for k, e in enumerate(singles):
            o, r, *_ = e.step({a: acts[k, j] for j, a in enumerate(e.possible_agents)})
            if not e.agents:
                assert k == 1 and infos["_final_obs"].tolist() == [False, True]
                ended_at = t
                np.testing.assert_array_equal(infos["final_obs"][1], np.stack([o[a] for a in e.possible_agents]))
                o, _ = e.reset()
            np.testing.assert_array_equal(obs[k], np.stack([o[a] for a in e.possible_agents]))
        if ended_at is not None and t > ended_at + 3:
            break
    assert ended_at is not None and not venv.done.any()
