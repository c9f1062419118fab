"""Environment speed beside its peers, in one run, through public APIs only. Prints figures; asserts nothing.

* fleet_env ``parallel_env("paper")`` (2 followers) against MPE2 ``simple_spread_v4`` (``_v3`` before MPE2 1.2) with N = 3, one env,
  random actions;
* ``fleet_env.vector_env`` on ``random`` with 3 followers at 32 and 256 copies against VMAS ``navigation``
  with 3 agents at 32 and 256 envs on the CPU with one torch thread, random actions;
* the expert (oracle) on one env and on 256 copies (the batched expert);
* ``--groups random1``: one env on ``random`` with 3 followers (no tape: its leader runs live), random actions.

Each figure is the median over ``--repeats`` windows (with the slowest and the fastest): timings on a shared
machine vary from run to run, and noise only ever adds time. fleet_env and its peer take turns window by
window, so both see the same load. Resets are included (auto-reset in the vector
envs). Each system first runs ``--warmup`` seconds untimed: the figures are a long run's steady state (a
single env on a fixed layout such as ``paper`` records its leader on its first episodes, :mod:`fleet_env.tape`,
and replays it after). MPE2 and VMAS come with the ``bench`` extra, in a venv of their own (``make bench`` makes ``.venv-bench``: MPE2's
``pygame-ce`` overwrites ``pygame``); a peer that is not
installed is reported as missing.

Run: python benchmarks/env_speed.py [--seconds S] [--repeats R] [--warmup S] [--groups single,vector32,...]

``--groups fleet,expert`` times only the single env (random actions, the expert), which also runs on a
checkout from before the batched engine: ``PYTHONPATH=DIR python benchmarks/env_speed.py --groups fleet,expert``.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

import fleet_env
from baselines import make_policy


def windows(steps, seconds: float, repeats: int) -> list[tuple[float, float, float]]:
    """(median, slowest, fastest) calls per second of each of ``steps`` over ``repeats`` windows each, the
    systems' windows taking turns (a peer and fleet_env see the same load on a shared machine)."""
    rates = [[] for _ in steps]
    for _ in range(repeats):
        for j, step in enumerate(steps):
            n, t0 = 0, time.perf_counter()
            while time.perf_counter() - t0 < seconds / repeats:
                step()
                n += 1
            rates[j].append(n / (time.perf_counter() - t0))
    return [(float(np.median(r)), min(r), max(r)) for r in rates]


def fleet_single(policy: str | None, scenario: str = "paper", **options):
    env = fleet_env.parallel_env(scenario, **options)
    pol = None if policy is None else make_policy(policy, env)
    rng = np.random.default_rng(0)
    N = len(env.possible_agents)
    state = {"obs": None, "infos": None, "block": rng.uniform(-1, 1, (1000, N, 2)).astype(np.float32), "k": 0}

    def step():
        if not env.agents:
            state["obs"], state["infos"] = env.reset()
            if pol is not None:
                pol.reset()
        if pol is None:
            if state["k"] == 1000:
                state["block"], state["k"] = rng.uniform(-1, 1, (1000, N, 2)).astype(np.float32), 0
            actions = {a: state["block"][state["k"], j] for j, a in enumerate(env.agents)}
            state["k"] += 1
        else:
            actions = pol.act(state["obs"], state["infos"])
        state["obs"], _, _, _, state["infos"] = env.step(actions)

    state["obs"], state["infos"] = env.reset(seed=0)
    return step, len(env.possible_agents)


def fleet_vector(copies: int, policy: str | None):
    venv = fleet_env.vector_env(copies, "random", scenario_options={"n_followers": 3})
    pol = None if policy is None else make_policy(policy, venv)
    rng = np.random.default_rng(0)
    state = {}
    state["obs"], state["infos"] = venv.reset(seed=0)

    def step():
        if pol is None:
            actions = rng.uniform(-1, 1, (copies, 3, 2))
        else:
            actions = pol.act(state["obs"], state["infos"])
            if "_final_obs" in state["infos"]:
                pol.reset(copies=np.flatnonzero(state["infos"]["_final_obs"]).tolist())
        state["obs"], _, _, _, state["infos"] = venv.step(actions)

    return step, copies * 3


def mpe2_single():
    try:  # MPE2 1.2 renamed simple_spread_v3 to simple_spread_v4
        from mpe2 import simple_spread_v4 as simple_spread
    except ImportError:
        from mpe2 import simple_spread_v3 as simple_spread

    env = simple_spread.parallel_env(N=3, max_cycles=25, continuous_actions=True)
    env.reset(seed=0)
    low, high = env.action_space(env.possible_agents[0]).low, env.action_space(env.possible_agents[0]).high
    rng = np.random.default_rng(0)
    state = {"k": 1000}

    def step():  # random actions from blocks drawn ahead, as fleet_single's
        if not env.agents:
            env.reset()
        if state["k"] == 1000:
            state["block"], state["k"] = rng.uniform(low, high, (1000, 3, len(low))).astype(np.float32), 0
        env.step({a: state["block"][state["k"], j] for j, a in enumerate(env.agents)})
        state["k"] += 1

    return step, 3


def vmas_vector(n_envs: int):
    import torch
    import vmas

    torch.set_num_threads(1)
    env = vmas.make_env("navigation", num_envs=n_envs, device="cpu", continuous_actions=True, n_agents=3, seed=0, max_steps=200)
    env.reset()
    gen = torch.Generator().manual_seed(0)

    def step():
        actions = [torch.rand((n_envs, 2), generator=gen) * 2 - 1 for _ in range(3)]
        _, _, dones, _ = env.step(actions)
        if dones.any():
            for i in torch.nonzero(dones).flatten().tolist():
                env.reset_at(i)

    return step, n_envs * 3


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=6.0, help="seconds per measurement, split into --repeats windows")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--warmup", type=float, default=10.0, help="seconds each system runs before it is timed")
    ap.add_argument("--groups", default="single,vector32,vector256,expert,expert256", help="which comparisons to run (comma-separated)")
    args = ap.parse_args()
    try:
        import torch

        torch_version = torch.__version__
    except ImportError:  # (only VMAS needs it)
        torch_version = "not installed"

    print(f"machine: {platform.machine()}, {platform.system()}, python {platform.python_version()}, numpy {np.__version__}, torch {torch_version}")
    print(f"{'system':58s} {'env-steps/s':>12} {'agent-steps/s':>14}   (slowest, fastest window: agent-steps/s)")
    groups = {  # each group measured together, windows taking turns
        "single": [("fleet_env parallel_env paper (2 followers), random", lambda: fleet_single(None)),
                   ("MPE2 simple_spread N=3, 1 env, random", mpe2_single)],
        "vector32": [("fleet_env vector_env random N=3, 32 copies, random", lambda: fleet_vector(32, None)),
                     ("VMAS navigation 3 agents, 32 envs, CPU, 1 thread", lambda: vmas_vector(32))],
        "vector256": [("fleet_env vector_env random N=3, 256 copies, random", lambda: fleet_vector(256, None)),
                      ("VMAS navigation 3 agents, 256 envs, CPU, 1 thread", lambda: vmas_vector(256))],
        "expert": [("fleet_env parallel_env paper, expert (oracle)", lambda: fleet_single("expert"))],
        "fleet": [("fleet_env parallel_env paper (2 followers), random", lambda: fleet_single(None))],  # (no peer)
        "random1": [("fleet_env parallel_env random (3 followers), random", lambda: fleet_single(None, "random", scenario_options={"n_followers": 3}))],
        "expert256": [("fleet_env vector_env random N=3, 256 copies, expert", lambda: fleet_vector(256, "expert"))],
    }
    unknown = [name for name in args.groups.split(",") if name not in groups]
    if unknown:  # (before anything runs)
        raise SystemExit(f"unknown group(s) {unknown}; groups are {list(groups)}")
    print(f"(each system runs {args.warmup:g} s before it is timed)")
    for name in args.groups.split(","):
        made = []
        for label, make in groups[name]:
            try:
                step, agents = make()
            except ImportError as exc:
                print(f"{label:58s} not installed ({exc.name}): `make bench` gives the peers a venv of their own (.venv-bench)")
                continue
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < args.warmup:
                step()
            made.append((label, step, agents))
        for (label, _, agents), (median, slowest, fastest) in zip(made, windows([m[1] for m in made], args.seconds, args.repeats)):
            copies = agents // 3 if "vector" in label or "VMAS" in label else 1
            print(f"{label:58s} {median * copies:12.0f} {median * agents:14.0f}   ({slowest * agents:.0f}, {fastest * agents:.0f})")


if __name__ == "__main__":
    main()
