"""Record the env's outputs as a reference, so a refactor of the engine can be checked against them.

Cases: ``paper`` and 20 ``random`` seeds (3 followers), each under random actions and under the expert
(oracle), plus ``paper`` with every condition and lidar noise on (the generator's draw order). The paper
cases run whole episodes (both reconfigurations), the random ones keep up to ``STEPS`` steps: per step and agent the observation, the reward, termination, truncation and
every numeric info leaf (:func:`flat_info`).

Run (from the repository root; rewrites ``tests/reference/outputs.npz``):

    python tests/reference/record.py

Recorded at commit 744f5e5 (before issue 12's engine), and again for env v3 (issue 21: the leader's clock and
limits, the observation's broadcast age, the expert's target estimator; then the clock's look-ahead and ceiling), and
for env v4 (issue 23: rate actions, the reward's precision term);
``tests/test_reference.py`` compares to 1e-9.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

STEPS = 150
RANDOM_SEEDS = range(7000, 7020)
NOISY = {
    "conditions": {"latency_steps": 2, "packet_loss": 0.2, "broadcast_position_std": 0.05, "broadcast_heading_std": 0.01,
                   "broadcast_speed_std": 0.02, "localisation_position_std": 0.05, "localisation_heading_std": 0.01},
    "observation": {"lidar": {"noise_std": 0.02}},
}
OUT = Path(__file__).with_name("outputs.npz")


def cases():
    """(name, scenario, overrides, seed, policy, steps) of every recorded case."""
    out = []
    for policy in ("random", "expert"):
        out.append((f"paper/{policy}", "paper", {}, 0, policy, 2000))
        out.append((f"paper-noisy/{policy}", "paper", NOISY, 3, policy, 2000))
        for s in RANDOM_SEEDS:
            out.append((f"random-{s}/{policy}", "random", {"scenario_options": {"n_followers": 3}}, s, policy, STEPS))
    return out


def flat_info(info: dict) -> np.ndarray:
    """Every numeric leaf of one agent's info, in a fixed order, as float64."""
    if "fleet" in info:  # the layout before issue 13: nested fleet, privileged and reward_terms entries
        fleet, ellipses = info["fleet"], info["privileged"]["obstacle_ellipses"]
        rewards = [info["reward_terms"][k] for k in ("tracking", "heading", "smoothness", "collision")]
    else:
        fleet, ellipses = info, info["obstacle_ellipses"][: info["n_obstacles"]]
        rewards = [info[f"reward_{k}"] for k in ("tracking", "heading", "smoothness", "collision")]
    parts = [
        info["target_pose"], info["target_velocity"], [info["tracking_error"], info["nearest_vehicle_distance"]],
        [float(info["collision"])], info["command"], rewards,
        [info["broadcast_age"], fleet["step"], float(fleet["reconfiguring"]), fleet["route_progress"], float(fleet["leader_done"])],
        np.ravel(fleet["formation"]), fleet["leader_pose"], np.ravel(ellipses),
    ]
    return np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts])


def run_case(make_env, make_expert, seed: int, policy: str, steps: int = STEPS) -> dict:
    """One case: arrays obs (T+1, N, D), info (T+1, N, I), reward/term/trunc (T, N)."""
    env = make_env()
    rng = np.random.default_rng(seed + 99)
    obs, infos = env.reset(seed=seed)
    agents = list(env.possible_agents)
    expert = make_expert(env) if policy == "expert" else None
    rec = {"obs": [[obs[a] for a in agents]], "info": [[flat_info(infos[a]) for a in agents]], "reward": [], "term": [], "trunc": []}
    for _ in range(steps):
        if not env.agents:
            break
        if expert is None:
            actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        else:
            actions = expert.act(obs, infos)
        obs, rew, term, trunc, infos = env.step(actions)
        rec["obs"].append([obs[a] for a in agents])
        rec["info"].append([flat_info(infos[a]) for a in agents])
        rec["reward"].append([rew[a] for a in agents])
        rec["term"].append([term[a] for a in agents])
        rec["trunc"].append([trunc[a] for a in agents])
    return {k: np.asarray(v) for k, v in rec.items()}


def main() -> None:
    import fleet_env
    from baselines.expert import ExpertPolicy

    arrays = {}
    for name, scenario, overrides, seed, policy, steps in cases():
        rec = run_case(lambda: fleet_env.parallel_env(scenario, **overrides), lambda e: ExpertPolicy(e, "oracle"), seed, policy, steps)
        for k, v in rec.items():
            arrays[f"{name}/{k}"] = v
        print(f"{name:28s} {len(rec['reward']):4d} steps")
    tmp = OUT.with_name(OUT.name + ".tmp.npz")  # (written whole, then renamed: an interrupted run keeps the old file)
    np.savez_compressed(tmp, **arrays)
    tmp.replace(OUT)
    print(f"wrote {OUT} ({OUT.stat().st_size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
