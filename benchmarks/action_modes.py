"""Rate against absolute actions (``fleet_env.actions``): the same training recipe under each mode.

Made by these commands (each pair run side by side, one core each), then this script on their folders:

    fleet-env train ppo --scenario all --action-mode rate --timesteps 1500000 --copies 45 --init-std 0.5 \
        --eval-every 500000 --threads 1 --out out/cmp/rate
    fleet-env train ppo --scenario all --action-mode absolute --timesteps 1500000 --copies 45 --init-std 0.5 \
        --eval-every 500000 --threads 1 --out out/cmp/absolute
    fleet-env train bc --scenario standard --episodes 3 --dagger 1 --dagger-episodes 2 --epochs 30 --workers 1 \
        --threads 1 --action-mode rate --out out/cmp/bc_rate
    fleet-env train bc --scenario standard --episodes 3 --dagger 1 --dagger-episodes 2 --epochs 30 --workers 1 \
        --threads 1 --action-mode absolute --out out/cmp/bc_absolute
    fleet-env benchmark --policy bc:out/cmp/bc_rate --policy bc:out/cmp/bc_absolute --policy ppo:out/cmp/rate \
        --policy ppo:out/cmp/absolute --suite counts --episodes 2 --out out/cmp/bench
    python benchmarks/action_modes.py --runs out/cmp

PPO: the mean per-step reward of each evaluation (every follower-episode of the run's evaluation episodes on
evaluation seeds, one per mixture part, summed returns over summed lengths). The benchmark's table (held-out
seeds; a model of either mode acts on the benchmark's rate env through the mapping's conversion) is in
``out/cmp/bench/results.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", default="out/cmp", help="the folder holding rate/ and absolute/ (PPO run folders)")
    args = ap.parse_args()
    rows = {}
    for mode in ("rate", "absolute"):
        ev = np.load(Path(args.runs) / mode / "runs" / "1" / "evaluations.npz")
        rows[mode] = {int(t): float(r.sum() / l.sum()) for t, r, l in zip(ev["timesteps"], ev["results"], ev["ep_lengths"])}
    steps = sorted(set(rows["rate"]) & set(rows["absolute"]))
    print("| PPO from scratch, evaluation reward per step | " + " | ".join(f"{t / 1e6:.1f} M" for t in steps) + " |")
    print("|---|" + "---|" * len(steps))
    for mode in rows:
        print(f"| {mode} | " + " | ".join(f"{rows[mode][t]:.3f}" for t in steps) + " |")


if __name__ == "__main__":
    main()
