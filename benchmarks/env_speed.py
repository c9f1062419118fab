"""Environment speed: steps/s for `paper` (N = 2) and `random` with N = 6, random actions and the expert,
plus a per-component breakdown of one env step. Prints figures; asserts nothing.

Each figure is the median over a few windows, with the slowest and the fastest window: timings on a
shared machine vary from run to run (noise only ever adds time, so the fastest window is the best estimate
of what the code itself costs; the median is what a training run sees).

Run: python benchmarks/env_speed.py [--seconds S] [--repeats R]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

import fleet_env
from baselines.expert import ExpertPolicy
from fleet_env import vehicle as vm


def _make(n):
    if n == 2:
        return fleet_env.parallel_env("paper"), "paper"
    return fleet_env.parallel_env("random", scenario_options={"n_followers": n}), f"random N={n}"


def steps_per_second(env, policy, seconds: float, repeats: int = 5) -> tuple[float, float, float]:
    """(median, slowest, fastest) steps/s over ``repeats`` windows of ``seconds / repeats`` each, stepping
    whole episodes (resets included). Random actions are drawn uniformly in [-1, 1] in blocks of 1,000
    steps, so the figure is the env's, not the sampler's."""
    rng = np.random.default_rng(0)
    n_agents = len(env.possible_agents)
    obs, infos = env.reset(seed=0)
    if policy is not None:
        policy.reset()
    block, k = rng.uniform(-1, 1, (1000, n_agents, 2)).astype(np.float32), 0
    rates = []
    for _ in range(repeats):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds / repeats:
            if not env.agents:
                obs, infos = env.reset()
                if policy is not None:
                    policy.reset()
            if policy is None:
                if k == len(block):
                    block, k = rng.uniform(-1, 1, (1000, n_agents, 2)).astype(np.float32), 0
                actions = {a: block[k, j] for j, a in enumerate(env.agents)}
                k += 1
            else:
                actions = policy.act(obs, infos)
            obs, _, _, _, infos = env.step(actions)
            n += 1
        rates.append(n / (time.perf_counter() - t0))
    return float(np.median(rates)), min(rates), max(rates)


def _timed(fn, totals: dict, name: str):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        totals[name] = totals.get(name, 0.0) + time.perf_counter() - t0
        return out

    return wrapper


def breakdown(env, steps: int = 3000) -> dict:
    """Microseconds per env step spent in each piece, measured in place: the pieces are wrapped with timers
    during ``steps`` steps of random actions (resets excluded), so each is timed amid the rest of the step
    (alone in a tight loop a piece runs up to ~2x faster: caches stay warm)."""
    totals: dict = {}
    rng = np.random.default_rng(1)
    kinematics = vm.step
    vm.step = _timed(kinematics, totals, "kinematics")  # the world calls vehicle.step through the module
    try:
        done = 0
        while done < steps:
            env.reset(seed=done)
            w, L = env.world, env.leader
            w.step = _timed(w.step, totals, "world")
            env.lidar.scan_at = _timed(type(env.lidar).scan_at.__get__(env.lidar), totals, "lidar")
            env._observe = _timed(type(env)._observe.__get__(env), totals, "observation")
            L.targets = _timed(L.targets, totals, "targets")
            L.command = _timed(L.command, totals, "leader command")
            L.after_step = _timed(L.after_step, totals, "leader after_step")
            block = rng.uniform(-1, 1, (steps, len(env.possible_agents), 2)).astype(np.float32)
            t0 = time.perf_counter()
            while env.agents and done < steps:
                env.step({a: block[done, j] for j, a in enumerate(env.agents)})
                done += 1
            totals["step"] = totals.get("step", 0.0) + time.perf_counter() - t0
    finally:
        vm.step = kinematics
        del env.lidar.scan_at, env._observe
    us = {k: v / steps * 1e6 for k, v in totals.items()}
    return {
        "kinematics (vehicle.step)": us["kinematics"],
        "pymunk and the rest of world.step": us["world"] - us["kinematics"],
        "lidar": us["lidar"],
        "observation, rewards, infos (besides lidar)": us["observation"] - us["lidar"],
        "leader (command + after_step)": us["leader command"] + us["leader after_step"],
        "targets (eq. (2)-(4))": us["targets"],
        "actions, dicts, the rest": us["step"] - us["world"] - us["observation"] - us["targets"] - us["leader command"] - us["leader after_step"],
        "whole step (timers included)": us["step"],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=5.0, help="seconds per measurement, split into --repeats windows")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {platform.system()}, python {platform.python_version()}, numpy {np.__version__}")
    for n in (2, 6):
        env, name = _make(n)
        rnd = steps_per_second(env, None, args.seconds, args.repeats)
        exp = steps_per_second(env, ExpertPolicy(env, "oracle"), args.seconds, args.repeats)
        for label, (median, slowest, fastest) in (("random actions", rnd), ("expert (oracle)", exp)):
            print(f"{name:14s} {label:16s} {median:6.0f} steps/s median   (slowest window {slowest:.0f}, fastest {fastest:.0f})")
        for k, us in breakdown(env).items():
            print(f"    {k:44s} {us:7.1f} us")


if __name__ == "__main__":
    main()
