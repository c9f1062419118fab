"""The oracle expert under each non-ideal condition of ``fleet_env.conditions`` on its own: how often its
speed command reverses, how often it moves by more than 0.05 m/s in a step, and its tracking error after
the first 20 s.

Protocol: ``random`` (3 followers) on seeds 91003-91007 and ``paper`` (seed 0), one whole episode each,
the expert (oracle) on every follower. The command is the expert's own (before the world's actuator
limits), while the leader drives its route (until it reports ``leader_done``: its stop at the route's
end is not the link's doing). A reversal is a step whose speed change and the previous step's have
opposite signs, both larger than 0.01 m/s. Counts are summed over the episodes and followers, and split
into those of the ramp from rest (the first ``RAMP_S`` seconds: every vehicle starts from rest) and
those after it; the errors (the true distance to the target) are the mean and the largest over
followers and steps from 20 s on, while the leader drives its route too.

    python benchmarks/expert_link.py [--episodes 5]
"""

from __future__ import annotations

import argparse

import numpy as np

import fleet_env
from baselines.expert import ExpertPolicy

CONDITIONS = {
    "ideal": {},
    "latency 0.3 s": {"latency_steps": 3},
    "packet loss 20 %": {"packet_loss": 0.2},
    "broadcast position 0.1 m": {"broadcast_position_std": 0.1},
    "broadcast heading 0.05 rad": {"broadcast_heading_std": 0.05},
    "broadcast speed 0.2 m/s": {"broadcast_speed_std": 0.2},
    "localisation 0.1 m": {"localisation_position_std": 0.1},
    "localisation heading 0.05 rad": {"localisation_heading_std": 0.05},
}


RAMP_S = 3.0  # [s] the ramp from rest: the start of every episode


def episode(scenario: str, seed: int, conditions: dict) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(reversals, big changes) each (ramp from rest, after it), and the error after 20 s (mean, largest)."""
    env = fleet_env.parallel_env(scenario, conditions=conditions, **({"scenario_options": {"n_followers": 3}} if scenario == "random" else {}))
    expert = ExpertPolicy(env, "oracle")
    obs, infos = env.reset(seed=seed)
    expert.reset(seed=seed)
    agents = list(env.possible_agents)
    commands, errors = [], []
    while env.agents:
        actions = expert.act(obs, infos)
        v, _ = env.action_map.commands(np.stack([actions[a] for a in agents]), env.engine.v[0, 1:], env.engine.gamma[0, 1:])
        if infos[agents[0]]["leader_done"]:
            break
        commands.append(v)
        obs, _, _, _, infos = env.step(actions)
        errors.append([infos[a]["tracking_error"] for a in agents])
    dv = np.diff(np.asarray(commands), axis=0)
    moved = np.abs(dv) > 0.01
    reversal = moved[1:] & moved[:-1] & (np.sign(dv[1:]) != np.sign(dv[:-1]))  # at the change dv[t + 1]
    big = np.abs(dv) > 0.05
    ramp = int(RAMP_S / env.dt)
    err = np.asarray(errors)[int(20.0 / env.dt):]
    return _split(reversal, ramp - 1), _split(big, ramp), float(err.mean()), float(err.max())


def _split(events: np.ndarray, first: int) -> np.ndarray:
    """The counts of ``events`` (steps, followers) before step ``first`` and from it on."""
    return np.array([events[:first].sum(), events[first:].sum()])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=5, help="random seeds from 91003 (default 5), plus paper")
    args = parser.parse_args()
    runs = [("random", 91003 + k) for k in range(args.episodes)] + [("paper", 0)]
    print(f"| condition | speed reversals: all (first {RAMP_S:g} s + after) | steps with abs(dv) > 0.05 m/s: all (first {RAMP_S:g} s + after) | error after 20 s: mean, largest [m] |")
    print("|---|---|---|---|")
    for name, cond in CONDITIONS.items():
        rows = [episode(sc, seed, cond) for sc, seed in runs]
        rev, big = sum(r[0] for r in rows), sum(r[1] for r in rows)
        print(f"| {name} | {rev.sum()} ({rev[0]} + {rev[1]}) | {big.sum()} ({big[0]} + {big[1]}) | {np.mean([r[2] for r in rows]):.3f}, {max(r[3] for r in rows):.3f} |", flush=True)


if __name__ == "__main__":
    main()
