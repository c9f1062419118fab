"""TorchRL on fleet_env: the batched ``FleetTorchRLEnv`` (one EnvBase over ``vector_env``, batch (K,)) beside
TorchRL's ``PettingZooWrapper`` over K separate ``parallel_env`` in a ``SerialEnv``, in one run. Prints
figures; asserts nothing.

Protocol: both step ``random`` with 3 followers, K copies, actions drawn from the action spec every step
(``rand_action``), through ``step_and_maybe_reset`` as TorchRL's collectors do (ended copies are reset,
each from its own generator: resets are part of the cost); each first runs ``--warmup`` seconds untimed,
then the two take turns for ``--repeats`` windows of ``--seconds / --repeats`` each (median, slowest,
fastest). The figure is agent-steps per second (copies x followers x steps / s). Needs the ``torchrl``
extra.

Run: python benchmarks/torchrl_speed.py [--copies 8,64] [--seconds S] [--repeats R] [--warmup S]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import torch

import fleet_env

warnings.filterwarnings("ignore")
from torchrl.envs import PettingZooWrapper, SerialEnv  # noqa: E402

from fleet_env.torchrl_env import FleetTorchRLEnv  # noqa: E402

OPTIONS = {"scenario_options": {"n_followers": 3}}


def stepper(env):
    td = env.reset()

    def step():
        nonlocal td
        _, td = env.step_and_maybe_reset(env.rand_action(td))

    return step


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--copies", default="8,64", help="comma-separated copy counts")
    ap.add_argument("--seconds", type=float, default=8.0, help="timed seconds per system and copy count")
    ap.add_argument("--repeats", type=int, default=4, help="windows per system")
    ap.add_argument("--warmup", type=float, default=3.0, help="untimed seconds per system first")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"agent-steps/s, median of {args.repeats} windows (slowest-fastest), random N=3, random actions, resets included")
    for K in [int(k) for k in args.copies.split(",")]:
        systems = {"FleetTorchRLEnv (batched)": FleetTorchRLEnv(K, "random", **OPTIONS),
                   "PettingZooWrapper x K (SerialEnv)": SerialEnv(K, lambda: PettingZooWrapper(env=fleet_env.parallel_env("random", **OPTIONS)))}
        steps = []
        for env in systems.values():
            env.set_seed(0)
            step = stepper(env)
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < args.warmup:
                step()
            steps.append(step)
        rates = [[] for _ in steps]
        for _ in range(args.repeats):
            for j, step in enumerate(steps):
                n, t0 = 0, time.perf_counter()
                while time.perf_counter() - t0 < args.seconds / args.repeats:
                    step()
                    n += 1
                rates[j].append(n * K * 3 / (time.perf_counter() - t0))
        base = float(np.median(rates[1]))
        for name, r in zip(systems, rates):
            print(f"K={K:4d}  {name:36s} {np.median(r):10,.0f} ({min(r):,.0f}-{max(r):,.0f})  {np.median(r) / base:5.2f}x")


if __name__ == "__main__":
    main()
