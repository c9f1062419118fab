"""Environment speed: steps/s for `paper` (N = 2) and `random` with N = 6, random actions and the expert,
plus a per-component breakdown of one env step. Prints figures; asserts nothing.

Run: python benchmarks/env_speed.py [--seconds S]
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


def steps_per_second(env, policy, seconds: float) -> float:
    rng = np.random.default_rng(0)
    obs, infos = env.reset(seed=0)
    if policy is not None:
        policy.reset()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        if not env.agents:
            obs, infos = env.reset()
            if policy is not None:
                policy.reset()
        if policy is None:
            actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        else:
            actions = policy.act(obs, infos)
        obs, _, _, _, infos = env.step(actions)
        n += 1
    return n / (time.perf_counter() - t0)


def _time(fn, seconds=0.5):
    fn()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn()
        n += 1
    return (time.perf_counter() - t0) / n * 1e6


def breakdown(env) -> dict:
    """Microseconds per call of each piece of a step, measured in place on a running episode."""
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(30):
        env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
    w, L = env.world, env.leader
    n = w.n_vehicles
    v, g = np.full(n, 1.0), np.zeros(n)
    pose = w.pose.copy()
    kin = _time(lambda: vm.step(pose, v, g, v, g, w.params, w.dt))
    world = _time(lambda: w.step(np.zeros(n), g))  # standing still: the same state each call
    lidar = _time(lambda: env.lidar.scan(w.pose, w.params, w.geometry, None, sensors=np.arange(1, n)))
    targets = _time(lambda: L.targets(1.0))
    leader = _time(lambda: L.command(w.pose[0]))
    obs = _time(lambda: env._observe([False] * (n - 1), False))
    return {"kinematics": kin, "pymunk (world step - kinematics)": world - kin, "lidar": lidar, "targets": targets,
            "leader (command)": leader, "observation (incl. lidar)": obs}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0)
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {platform.system()}, python {platform.python_version()}, numpy {np.__version__}")
    for n in (2, 6):
        env, name = _make(n)
        rnd = steps_per_second(env, None, args.seconds)
        exp = steps_per_second(env, ExpertPolicy(env, "oracle"), args.seconds)
        print(f"{name:14s} random actions {rnd:8.0f} steps/s   expert (oracle) {exp:8.0f} steps/s")
        for k, us in breakdown(env).items():
            print(f"    {k:34s} {us:7.1f} us")


if __name__ == "__main__":
    main()
