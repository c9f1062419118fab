"""Environment speed beside its peers, in one run, through public APIs only. Prints figures; asserts nothing.

Protocol: each system is stepped as its users run it at its best, under uniform random actions every step
(drawn ahead in blocks, the same for every system), first ``--warmup`` seconds untimed, then ``--seconds``
timed per figure, split into ``--repeats`` windows that the systems of a comparison take in turn (so they
see the same load on a shared machine; each figure is the median window, with the slowest and fastest):

* single env: fleet_env ``parallel_env`` on ``paper`` (2 followers) and on ``random`` with 3 and with 6
  followers, with their default episode ends (a contact ends the episode) and a reset when an episode
  ends: the resets (on ``random`` a layout drawn and certified each time) are part of the cost; beside
  them ``paper`` with contacts held (``end_on_collision=False``: episodes run to their horizon). The peer:
  MPE2 ``simple_spread_v4`` (``_v3`` before MPE2 1.2), N = 3, continuous actions, ``max_cycles`` 100,000
  (a long episode: no reset in the timed windows).
* vector: ``fleet_env.vector_env`` on ``random`` with 3 followers at 1, 32, 256 and 1,024 copies (default
  episode ends, auto-reset), plus contacts held at 256; the peer: VMAS ``navigation`` with 3 agents at the
  same env counts, CPU, one torch thread, no ``max_steps`` (VMAS's default: an env resets only when its
  scenario says it is done, with ``reset_at``, as its users do).
* the expert (oracle): one env on ``paper``, and 256 copies of ``random`` N = 3 (the batched expert:
  env-steps/s with it, and the time of one ``act`` call for the batch).

MPE2 and VMAS come with the ``bench`` extra, in a venv of their own (``make bench`` makes ``.venv-bench``:
MPE2's ``pygame-ce`` overwrites ``pygame``); a peer that is not installed is reported as missing.

Run: python benchmarks/env_speed.py [--seconds S] [--repeats R] [--warmup S] [--groups single,vector256,...]
(``--groups fleet,expert`` times the single env alone, with random actions and with the expert.)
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


def fleet_vector(copies: int, policy: str | None, **options):
    venv = fleet_env.vector_env(copies, "random", scenario_options={"n_followers": 3}, **options)
    pol = None if policy is None else make_policy(policy, venv)
    rng = np.random.default_rng(0)
    state = {"k": 0, "block": rng.uniform(-1, 1, (64, copies, 3, 2))}
    state["obs"], state["infos"] = venv.reset(seed=0)

    def step():
        if pol is None:
            if state["k"] == len(state["block"]):
                state["block"], state["k"] = rng.uniform(-1, 1, (64, copies, 3, 2)), 0
            actions = state["block"][state["k"]]
            state["k"] += 1
        else:
            actions = pol.act(state["obs"], state["infos"])
            if "_final_obs" in state["infos"]:
                pol.reset(copies=np.flatnonzero(state["infos"]["_final_obs"]).tolist())
        state["obs"], _, _, _, state["infos"] = venv.step(actions)

    return step, copies * 3


def expert_act(copies: int):
    """The batched expert's act() on a fixed observation of ``copies`` copies (agents 0: timed per call)."""
    venv = fleet_env.vector_env(copies, "random", scenario_options={"n_followers": 3})
    pol = make_policy("expert", venv)
    obs, infos = venv.reset(seed=0)
    pol.reset(seed=list(range(copies)))
    return (lambda: pol.act(obs, infos)), 0


def mpe2_single():
    try:  # MPE2 1.2 renamed simple_spread_v3 to simple_spread_v4
        from mpe2 import simple_spread_v4 as simple_spread
    except ImportError:
        from mpe2 import simple_spread_v3 as simple_spread

    env = simple_spread.parallel_env(N=3, max_cycles=100_000, continuous_actions=True)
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
    env = vmas.make_env("navigation", num_envs=n_envs, device="cpu", continuous_actions=True, n_agents=3, seed=0)
    env.reset()
    gen = torch.Generator().manual_seed(0)
    state = {"k": 64}

    def step():
        if state["k"] == 64:
            state["block"], state["k"] = torch.rand((64, 3, n_envs, 2), generator=gen) * 2 - 1, 0
        actions = list(state["block"][state["k"]])
        state["k"] += 1
        _, _, dones, _ = env.step(actions)
        if dones.any():
            for i in torch.nonzero(dones).flatten().tolist():
                env.reset_at(i)

    return step, n_envs * 3


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=4.0, help="seconds per figure, split into --repeats windows")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--warmup", type=float, default=5.0, help="seconds each system runs before it is timed")
    ap.add_argument("--groups", default="single,vector1,vector32,vector256,vector1024,expert,expert256",
                    help="which comparisons to run (comma-separated)")
    args = ap.parse_args()
    try:
        import torch

        torch_version = torch.__version__
    except ImportError:  # (only VMAS needs it)
        torch_version = "not installed"

    print(f"machine: {platform.machine()}, {platform.system()}, python {platform.python_version()}, numpy {np.__version__}, torch {torch_version}")
    print(f"{'system':58s} {'env-steps/s':>12} {'agent-steps/s':>14}   (slowest, fastest window: agent-steps/s)")
    held = {"termination": {"end_on_collision": False}}
    groups = {  # each group measured together, windows taking turns
        "single": [("fleet_env parallel_env paper (2 followers), random", lambda: fleet_single(None)),
                   ("fleet_env parallel_env paper, contacts held", lambda: fleet_single(None, **held)),
                   ("fleet_env parallel_env random N=3, random", lambda: fleet_single(None, "random", scenario_options={"n_followers": 3})),
                   ("fleet_env parallel_env random N=6, random", lambda: fleet_single(None, "random", scenario_options={"n_followers": 6})),
                   ("MPE2 simple_spread N=3, 1 env, random", mpe2_single)],
        "expert": [("fleet_env parallel_env paper, expert (oracle)", lambda: fleet_single("expert"))],
        "fleet": [("fleet_env parallel_env paper (2 followers), random", lambda: fleet_single(None))],  # (no peer: runs on older checkouts)
        "expert256": [("fleet_env vector_env random N=3, 256 copies, expert", lambda: fleet_vector(256, "expert")),
                      ("  the batched expert's act() alone, 256 copies", lambda: expert_act(256))],
    }
    for n in (1, 32, 256, 1024):
        groups[f"vector{n}"] = [(f"fleet_env vector_env random N=3, {n} copies, random", lambda n=n: fleet_vector(n, None))]
        if n == 256:
            groups[f"vector{n}"].append((f"fleet_env vector_env random N=3, {n} copies, contacts held", lambda n=n: fleet_vector(n, None, **held)))
        groups[f"vector{n}"].append((f"VMAS navigation 3 agents, {n} envs, CPU, 1 thread", lambda n=n: vmas_vector(n)))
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
            if agents == 0:  # a call timed on its own
                print(f"{label:58s} {1e3 / median:9.2f} ms a call ({1e3 / fastest:.2f}, {1e3 / slowest:.2f})")
                continue
            copies = agents // 3 if "vector" in label or "VMAS" in label else 1
            print(f"{label:58s} {median * copies:12.0f} {median * agents:14.0f}   ({slowest * agents:.0f}, {fastest * agents:.0f})")


if __name__ == "__main__":
    main()
