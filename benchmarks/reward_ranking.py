"""The reward's ranking of followers: the per-step reward of the expert, of followers at about 10x and 40x
its tracking error, and of random actions, on the same episodes.

Protocol: ``paper`` (seed 0) and ``random`` with 3 followers on benchmark seeds 1,000,000-1,000,002, the
default reward and episode ends, ideal link. The followers at 10x and 40x the expert's error are the oracle
expert following a point 0.3 m and 1 m to the left of its target (``baselines.simple.Offset``); random
actions are uniform in the box (seed 0). Per policy: the mean per-step reward over every follower-step, the
mean of each reward term, the mean tracking error, and the steps played (an episode ends at the first
contact, so a policy that collides plays fewer).

    python benchmarks/reward_ranking.py
"""

from __future__ import annotations

import argparse

import numpy as np

import fleet_env
from baselines.expert import ExpertPolicy
from baselines.simple import Offset, RandomAction
from fleet_env.terms import REWARD

EPISODES = [("paper", {}, 0)] + [("random", {"n_followers": 3}, s) for s in (1_000_000, 1_000_001, 1_000_002)]
POLICIES = {
    "expert": lambda env: ExpertPolicy(env, "oracle"),
    "expert 0.3 m off": lambda env: Offset(ExpertPolicy(env, "oracle"), 0.3),
    "expert 1 m off": lambda env: Offset(ExpertPolicy(env, "oracle"), 1.0),
    "random actions": lambda env: RandomAction(env),
}


def play(make, scenario: str, options: dict, seed: int) -> dict:
    """Per-step rewards, terms and errors of one episode (arrays over follower-steps)."""
    env = fleet_env.parallel_env(scenario, scenario_options=options)
    policy = make(env)
    obs, infos = env.reset(seed=seed)
    policy.reset(seed=0)
    rows = {"reward": [], "error": [], "collisions": 0, **{name: [] for name in REWARD}}
    while env.agents:
        obs, rewards, _, _, infos = env.step(policy.act(obs, infos))
        for a, r in rewards.items():
            rows["reward"].append(r)
            rows["error"].append(infos[a]["tracking_error"])
            rows["collisions"] += bool(infos[a]["collision"])
            for name in REWARD:
                rows[name].append(infos[a][f"reward_{name}"])
    return rows


def main() -> None:
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()
    print(f"{'policy':<18} {'reward/step':>11} {'error [m]':>9} {'steps':>6} {'contacts':>8}  " + " ".join(f"{n:>10}" for n in REWARD))
    for name, make in POLICIES.items():
        runs = [play(make, sc, opts, seed) for sc, opts, seed in EPISODES]
        cat = {k: np.concatenate([np.asarray(r[k], dtype=float) for r in runs]) for k in ("reward", "error", *REWARD)}
        steps = len(cat["reward"])
        contacts = sum(r["collisions"] for r in runs)
        terms = " ".join(f"{cat[n].mean():>10.3f}" for n in REWARD)
        print(f"{name:<18} {cat['reward'].mean():>11.3f} {cat['error'].mean():>9.3f} {steps:>6} {contacts:>8}  {terms}")


if __name__ == "__main__":
    main()
