"""Where a ``vector_env`` step's time goes: wall time per step of each named stage, under random actions.

Each stage's method is wrapped with a timer (so the figures include the wrapping's own ~1 µs a call and
nest: "simulate" holds the leaders, the Space's move and the targets; "reset_copies" holds the layouts drawn
and the copies reset). ``random`` with 3 followers, default episode ends with auto-reset (as
``benchmarks/env_speed.py``), 200 steps untimed, then ``--steps`` timed. Prints figures; asserts nothing.

Run: python benchmarks/step_stages.py [--copies 256] [--steps 400]
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np

import fleet_env
from fleet_env import engine, leader, terms, vector, world

#: (owner, method, label): the stages timed
STAGES = (
    (vector.FleetVectorEnv, "step", "vector step (all)"),
    (engine.Engine, "_simulate", "  simulate (all)"),
    (engine.Engine, "_leader_command", "    leaders' command"),
    (world.SharedSpace, "move", "    pymunk Spaces' move"),
    (leader.Leaders, "after_step", "    leaders' bookkeeping"),
    (engine.Engine, "_set_targets", "    targets and preview"),
    (engine.Engine, "output", "  output (all)"),
    (engine.Engine, "_view", "    view (sensors, frames)"),
    (engine.Engine, "_observe", "    observations"),
    (terms, "rewards", "    rewards"),
    (engine.Engine, "_infos", "    infos"),
    (vector.FleetVectorEnv, "reset_copies", "  auto-resets (all)"),
    (engine.Engine, "draw_layout", "    layouts drawn"),
    (engine.Engine, "reset_copy", "    copies reset"),
)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--copies", type=int, default=256)
    ap.add_argument("--steps", type=int, default=400)
    args = ap.parse_args()
    spent = collections.defaultdict(float)

    def timed(fn, label):
        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                spent[label] += time.perf_counter() - t0
        return wrapper

    for owner, name, label in STAGES:
        setattr(owner, name, timed(getattr(owner, name), label))
    K = args.copies
    venv = fleet_env.vector_env(K, "random", scenario_options={"n_followers": 3})
    rng = np.random.default_rng(0)
    venv.reset(seed=0)
    for _ in range(200):
        venv.step(rng.uniform(-1, 1, (K, 3, 2)))
    actions = rng.uniform(-1, 1, (args.steps, K, 3, 2))
    spent.clear()
    t0 = time.perf_counter()
    for a in actions:
        venv.step(a)
    wall = time.perf_counter() - t0
    print(f"vector_env random N=3, {K} copies: {args.steps * K * 3 / wall:,.0f} agent-steps/s with the timers, {wall / args.steps * 1e3:.3f} ms a step")
    for _, _, label in STAGES:
        print(f"{label:30s} {spent[label] / args.steps * 1e3:8.3f} ms a step")


if __name__ == "__main__":
    main()
