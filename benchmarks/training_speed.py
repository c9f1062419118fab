"""Training-side speed: SB3 PPO transitions/s on the SB3 VecEnv and expert demonstrations recorded per second.

PPO runs with ``fleet-env train ppo``'s own settings (``training.ppo.train_ppo``'s defaults: 256 steps per
row a rollout, 5 epochs of 1,024-sample batches, the ``training.common.POLICY_KWARGS`` network, observations
and rewards normalised), on ``random:3`` with 64 copies (192 rows), timed after one warm-up rollout and
update. Beside it, the same learner on a null VecEnv (the same spaces and rows, constant observations, no
env cost): what SB3 alone does in those settings, so the gap between the two is the env's. Both with
torch's threads at 1 and at 2 (SB3 steps the env and updates in turn, so its update may take both cores).
The SB3 VecEnv alone on ``random:3`` and on the ``all`` mixture with one and four copies per part (each
part's copies are one vector env: a step costs about one engine step per part, whatever its copies).

Only APIs that exist before and after the batched engine (``training.vec_env.FleetVecEnv``,
``training.mixture.parse``, ``training.bc.record``; the ``all`` mixture's figures are skipped where a
checkout has no such mixture), so the same script measures an older checkout beside this one in one run (``--compare DIR`` runs it again with DIR first on the path). Prints figures; asserts
nothing.

Run: python benchmarks/training_speed.py [--compare /path/to/old/checkout]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time


def _recipe() -> dict:
    """``fleet-env train ppo``'s PPO settings (its defaults)."""
    import inspect

    from training.ppo import train_ppo

    d = {k: v.default for k, v in inspect.signature(train_ppo).parameters.items()}
    return {k: d[k] for k in ("n_steps", "batch_size", "n_epochs", "learning_rate")}


class _NullVecEnv:
    """A VecEnv of ``rows`` rows with ``like``'s spaces that costs nothing: constant observations, zero
    rewards, no episode end (what SB3's learner alone does)."""

    def __new__(cls, like):
        from stable_baselines3.common.vec_env.base_vec_env import VecEnv
        import numpy as np

        class Null(VecEnv):
            def __init__(self):
                super().__init__(like.num_envs, like.observation_space, like.action_space)
                self._obs = np.random.default_rng(0).uniform(-1, 1, (like.num_envs,) + like.observation_space.shape).astype(np.float32)
                self._rewards, self._dones = np.zeros(like.num_envs, dtype=np.float32), np.zeros(like.num_envs, dtype=bool)
                self._infos = [{} for _ in range(like.num_envs)]

            def reset(self):
                return self._obs.copy()

            def step_async(self, actions):
                pass

            def step_wait(self):
                return self._obs.copy(), self._rewards.copy(), self._dones.copy(), [{} for _ in self._infos]

            def close(self):
                pass

            def get_attr(self, name, indices=None):
                return [None] * self.num_envs

            def set_attr(self, name, value, indices=None):
                pass

            def env_method(self, name, *args, indices=None, **kwargs):
                return [None] * self.num_envs

            def env_is_wrapped(self, wrapper_class, indices=None):
                return [False] * self.num_envs

        return Null()


def ppo_rate(copies: int, timesteps: int, threads: int = 1, null: bool = False) -> float:
    """PPO transitions/s with ``fleet-env train ppo``'s settings on ``copies`` copies of random:3 (or, with
    ``null``, on a null VecEnv of the same rows)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from training.common import POLICY_KWARGS
    from training.vec_env import FleetVecEnv

    try:  # train ppo's VecNormalize (with its std floor), where the checkout has it
        from training.common import FlooredVecNormalize as VecNormalize  # noqa: F811
    except ImportError:
        pass

    torch.set_num_threads(threads)
    env = FleetVecEnv(copies, "random:3")
    if null:
        env = _NullVecEnv(env)
    env = VecNormalize(VecMonitor(env), norm_obs=True, norm_reward=True, clip_obs=10.0)
    rows = env.num_envs
    model = PPO("MlpPolicy", env, **_recipe(), policy_kwargs=POLICY_KWARGS, seed=0, device="cpu", verbose=0)
    model.learn(rows * model.n_steps)  # warm-up: one rollout and update
    start, t0 = model.num_timesteps, time.perf_counter()
    model.learn(timesteps, reset_num_timesteps=False)
    return (model.num_timesteps - start) / (time.perf_counter() - t0)


def env_rate(copies: int, steps: int, scenario: str = "random:3") -> float:
    import numpy as np

    from training.vec_env import FleetVecEnv

    env = FleetVecEnv(copies, scenario)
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
    # the 45-part mixture: each part's copies are one vector env, so a step costs ~one engine step per part
    for copies in (45, 180):
        try:
            out[f"SB3 VecEnv on the 'all' mixture (45 parts), {copies} copies, random actions: transitions/s"] = env_rate(copies, 100, "all")
        except ValueError:  # (a checkout from before the 'all' mixture)
            pass
    r = _recipe()
    settings = f"n_steps {r['n_steps']}, batch {r['batch_size']}, {r['n_epochs']} epochs"
    rollout = 3 * 64 * r["n_steps"]
    for threads in (1, 2):
        out[f"PPO (train ppo's {settings}), random:3, 64 copies (192 rows), {threads} torch thread(s): transitions/s"] = ppo_rate(64, 2 * rollout, threads)
        out[f"  the same learner on a null VecEnv (192 rows, no env cost), {threads} thread(s): transitions/s"] = ppo_rate(64, 2 * rollout, threads, null=True)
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
