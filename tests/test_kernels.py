"""The compiled kernels (fleet_env._jit): with NUMBA_DISABLE_JIT=1 the same code runs as plain Python (the
debugging path) and gives the same episode."""

import os
import subprocess
import sys

import numpy as np

EPISODE = """
import sys
import numpy as np
import fleet_env

env = fleet_env.parallel_env("random", scenario_options={"n_followers": 3, "field_obstacles": 8})
obs, _ = env.reset(seed=5)
rng = np.random.default_rng(0)
rows = []
for _ in range(25):
    obs, rewards, _, _, infos = env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
    rows.append(np.concatenate([np.concatenate([obs[a], [rewards[a]]]) for a in sorted(obs)]))
np.save(sys.argv[1], np.array(rows))
"""


def test_the_plain_python_path_gives_the_compiled_episode(tmp_path):
    """A short `random` episode (3 followers, obstacles in lidar range) under random actions, run once
    compiled and once with NUMBA_DISABLE_JIT=1 in a fresh interpreter: observations (the lidar included)
    and rewards equal to 1e-9."""
    runs = {}
    for name, flag in (("compiled", "0"), ("python", "1")):
        out = tmp_path / f"{name}.npy"
        env = dict(os.environ, NUMBA_DISABLE_JIT=flag)
        subprocess.run([sys.executable, "-c", EPISODE, str(out)], check=True, env=env, timeout=300)
        runs[name] = np.load(out)
    assert runs["compiled"].shape == runs["python"].shape and len(runs["compiled"]) == 25
    np.testing.assert_allclose(runs["python"], runs["compiled"], rtol=0, atol=1e-9)
    import fleet_env

    lidar = fleet_env.parallel_env("random", scenario_options={"n_followers": 3}).observation_layout["lidar"]
    block = runs["compiled"].shape[1] // 3
    seen = np.concatenate([runs["compiled"][:, f * block :][:, lidar] for f in range(3)], axis=1)
    assert seen.min() < seen.max()  # (the beams hit something: the kernel's path was taken)
