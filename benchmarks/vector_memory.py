"""Memory of the batch path over a long run: ``fleet_env.vector_env`` with 256 copies of ``random`` (3
followers) for 10^6 copy-steps (3,907 vector steps, episodes auto-resetting), the process's resident memory
printed every 500 steps. Bounded memory means the figure levels off instead of growing with the steps.

Run: python benchmarks/vector_memory.py [--copies K] [--steps S]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import fleet_env


def rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        pages = int(fh.read().split()[1])
    import os

    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--copies", type=int, default=256)
    ap.add_argument("--steps", type=int, default=None, help="vector steps (default: 10^6 copy-steps)")
    args = ap.parse_args()
    steps = args.steps or -(-1_000_000 // args.copies)
    venv = fleet_env.vector_env(args.copies, "random", scenario_options={"n_followers": 3})
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    t0, episodes = time.perf_counter(), 0
    print(f"{'step':>6} {'copy-steps':>11} {'episodes ended':>15} {'RSS [MB]':>9} {'trajectory rows':>16}")
    for k in range(1, steps + 1):
        _, _, _, _, infos = venv.step(rng.uniform(-1, 1, (args.copies, 3, 2)))
        episodes += int(infos["_final_obs"].sum()) if "_final_obs" in infos else 0
        if k % 500 == 0 or k == steps:
            rows = venv.engine.trajectories.s0.shape[1]
            print(f"{k:6d} {k * args.copies:11d} {episodes:15d} {rss_mb():9.1f} {rows:16d}")
    print(f"{steps * args.copies / (time.perf_counter() - t0):.0f} copy-steps/s over the run")


if __name__ == "__main__":
    main()
