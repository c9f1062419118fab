"""Memory stays flat over long runs: 10^5 steps of one single env (one long episode on `paper`, the leader
done after ~1,400 steps and the episode going on) and 10^6 copy-steps of a vector env (auto-resets)."""

import os

import numpy as np
import pytest

import fleet_env


def _rss_mb() -> float:
    return int(open("/proc/self/statm").read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


pytestmark = [pytest.mark.slow, pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="reads /proc/self/statm")]


def test_a_long_single_episode_keeps_its_memory_flat():
    """One episode of 10^5 steps on `paper` (contacts held, so random actions never end it): the resident
    memory after step 10^5 is within 50 MB of that after step 5,000 (the leader's tape stops at the
    route's end; the live leader after it keeps nothing per step)."""
    env = fleet_env.parallel_env("paper", max_steps=10**5 + 1, termination={"end_on_collision": False})
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    start = None
    for k in range(10**5):
        if k == 5000:
            start = _rss_mb()
        env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
    assert env.agents  # (one episode all along)
    assert _rss_mb() - start < 50.0


def test_a_million_copy_steps_keep_the_memory_flat():
    """64 copies of `random` (3 followers) for 15,625 steps (10^6 copy-steps, auto-resets): the resident
    memory at the end is within 50 MB of that after the first 1,000 steps."""
    venv = fleet_env.vector_env(64, "random", scenario_options={"n_followers": 3})
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    start = None
    for k in range(15_625):
        if k == 1000:
            start = _rss_mb()
        venv.step(rng.uniform(-1, 1, (64, 3, 2)))
    assert _rss_mb() - start < 50.0
