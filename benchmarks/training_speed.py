"""Training-side speed: SB3 PPO transitions/s on the SB3 VecEnv and expert demonstrations recorded per second.

Only APIs that exist before and after the batched engine (``training.vec_env.FleetVecEnv``,
``training.mixture.parse``, ``training.bc.record``), so the same script measures an older checkout beside
this one in one run (``--compare DIR`` runs it again with DIR first on the path). Prints figures; asserts
nothing.

Run: python benchmarks/training_speed.py [--compare /path/to/old/checkout]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time


def ppo_rate(copies: int, timesteps: int) -> float:
    import torch
    from stable_baselines3 import PPO

    from training.vec_env import FleetVecEnv

    torch.set_num_threads(1)
    env = FleetVecEnv(copies, "random:3")
    rows = env.num_envs
    model = PPO("MlpPolicy", env, n_steps=max(16, 2048 // rows), batch_size=256, n_epochs=5, seed=0, device="cpu", verbose=0)
    model.learn(rows * model.n_steps)  # warm-up: one rollout and update
    t0 = time.perf_counter()
    model.learn(timesteps, reset_num_timesteps=False)
    return timesteps / (time.perf_counter() - t0)


def env_rate(copies: int, steps: int) -> float:
    import numpy as np

    from training.vec_env import FleetVecEnv

    env = FleetVecEnv(copies, "random:3")
    env.seed(0)
    env.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, env.num_envs, 2)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    return steps * env.num_envs / (time.perf_counter() - t0)


def record_rate(episodes: int) -> float:
    from training import bc, mixture

    parts = mixture.parse("random:3", max_steps=300)
    t0 = time.perf_counter()
    data = bc.record(parts, episodes, seed=0, workers=1, progress=False)
    return len(data["obs"]) / (time.perf_counter() - t0)


def measure() -> dict:
    out = {}
    for copies in (8, 64):
        out[f"SB3 VecEnv random:3, {copies} copies ({3 * copies} rows), random actions: transitions/s"] = env_rate(copies, max(20, 4000 // copies))
    for copies in (8, 64):
        out[f"PPO on random:3, {copies} copies ({3 * copies} rows): transitions/s"] = ppo_rate(copies, 3 * copies * max(16, 2048 // (3 * copies)) * 4)
    record_rate(2)  # warm this process's caches (layout certificates, reconfiguration schedules)
    out["expert demonstrations, random:3, 32 episodes of 300 steps: samples/s"] = record_rate(32)
    out["expert demonstrations, random:3, 256 episodes of 300 steps: samples/s"] = record_rate(256)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--compare", default=None, help="an older checkout to measure beside this one")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.json:
        import json

        print(json.dumps(measure()))
        return
    import json

    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    columns = {}
    for label, root in [("this checkout", here)] + ([("compare", os.path.abspath(args.compare))] if args.compare else []):
        env = dict(os.environ, PYTHONPATH=root)
        run = subprocess.run([sys.executable, os.path.abspath(__file__), "--json"], cwd=root, env=env, capture_output=True, text=True, check=True)
        columns[label] = json.loads(run.stdout.strip().splitlines()[-1])
    names = list(next(iter(columns.values())))
    head = "".join(f"{c:>16}" for c in columns)
    print(f"{'measure':78s}{head}")
    for n in names:
        print(f"{n:78s}" + "".join(f"{columns[c].get(n, float('nan')):16.0f}" for c in columns))


if __name__ == "__main__":
    main()
