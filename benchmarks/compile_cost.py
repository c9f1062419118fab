"""What the first run on a machine compiles, and what it costs: the step's numba kernels. Prints figures;
asserts nothing.

Protocol: a child process with an empty numba cache (``NUMBA_CACHE_DIR`` a new temporary folder, removed
after), then one with that cache warm, each timing the import of ``fleet_env`` and of the expert
(``baselines.expert``), the first ``parallel_env`` with its expert and their resets, and the first
``--steps`` steps under the oracle expert (the lidar, the laws, the selector and the estimator are then
compiled too); the cold one also lists each kernel's own compile time (numba's ``numba:compile`` events, a
callee's time counted once, in the callee). ``PYTHONPATH=OTHER_CHECKOUT`` measures another checkout's
kernels with this script.

Run: python benchmarks/compile_cost.py [--scenario paper] [--steps 30] [--top 15]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import tempfile
import time


def child(scenario: str, steps: int) -> dict:
    """The timings of one cold or warm start, and each kernel's own compile time [s]."""
    from numba.core import event

    with event.install_recorder("numba:compile") as rec:
        t0 = time.perf_counter()
        import fleet_env
        from baselines.expert import ExpertPolicy

        t_import = time.perf_counter() - t0
        t0 = time.perf_counter()
        env = fleet_env.parallel_env(scenario)
        expert = ExpertPolicy(env, "oracle")
        obs, infos = env.reset(seed=0)
        expert.reset(seed=0)
        t_reset = time.perf_counter() - t0
        t0 = time.perf_counter()
        for _ in range(steps):
            obs, _, _, _, infos = env.step(expert.act(obs, infos))
        t_steps = time.perf_counter() - t0
    stack, own = [], collections.defaultdict(float)
    for ts, ev in rec.buffer:
        fn = ev.data["dispatcher"].py_func
        if ev.is_start:
            stack.append([f"{fn.__module__}.{fn.__name__}", ts, 0.0])
        else:
            name, start, inner = stack.pop()
            own[name] += ts - start - inner
            if stack:
                stack[-1][2] += ts - start
    return {"import": t_import, "reset": t_reset, "steps": t_steps, "kernels": dict(own)}


def run(cache: str, args) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, __file__, "--child", "--scenario", args.scenario, "--steps", str(args.steps)],
                         env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--top", type=int, default=15, help="kernels listed, longest compile first")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.scenario, args.steps)))
        return
    with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
        cold, warm = run(cache, args), run(cache, args)
    print(f"{args.scenario}, oracle expert, {args.steps} steps: imports / env, expert and resets / first steps [s]")
    for name, r in (("empty cache", cold), ("warm cache", warm)):
        print(f"  {name:12s} {r['import']:6.2f} {r['reset']:6.2f} {r['steps']:6.2f}")
    kernels = cold["kernels"]
    print(f"compiled with the empty cache: {len(kernels)} kernels, {sum(kernels.values()):.2f} s; the longest:")
    for name, t in sorted(kernels.items(), key=lambda kv: -kv[1])[: args.top]:
        print(f"  {t:6.2f} s  {name}")


if __name__ == "__main__":
    main()
