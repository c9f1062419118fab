"""Behaviour cloning from the expert, with optional DAgger rounds (``fleet-env train bc``).

Demonstrations: the oracle expert drives ``episodes`` episodes (seeds 0, 1, ...); every follower's
(observation, expert action) pair is a sample. Saved as ``demos.npz`` (arrays ``obs`` (M, D) float32,
``actions`` (M, 2) float32, ``episode`` (M,) int, ``agent`` (M,) int): Minari's format is single-agent, and
the multi-agent rows with parameter sharing fit a flat array more cleanly.

The network is SB3's PPO ``MlpPolicy`` (same as ``training.ppo``), trained by regression of its mean action
on the expert's, on observations normalised with the demonstrations' statistics (saved as a VecNormalize, so
``fleet-env train ppo --init-from`` can fine-tune it). DAgger: the learner drives, the expert labels, the
new samples join the data and the network is trained again.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from training.common import LearnedPolicy, POLICY_KWARGS, make_vec_env, save_run


def record(scenario: str, episodes: int, seed_base: int = 0, driver=None, max_steps: int | None = None, **env_kwargs):
    """Expert-labelled samples; ``driver`` (a policy) acts instead of the expert when given (DAgger)."""
    import fleet_env
    from baselines.expert import ExpertPolicy

    if max_steps:
        env_kwargs["max_steps"] = max_steps
    obs_rows, act_rows, ep_rows, agent_rows = [], [], [], []
    for k in range(episodes):
        env = fleet_env.parallel_env(scenario, **env_kwargs)
        expert = ExpertPolicy(env, "oracle")
        obs, infos = env.reset(seed=seed_base + k)
        while env.agents:
            label = expert.act(obs, infos)
            for i, a in enumerate(env.agents):
                obs_rows.append(obs[a])
                act_rows.append(label[a])
                ep_rows.append(seed_base + k)
                agent_rows.append(i)
            actions = label if driver is None else driver.act(obs, infos)
            obs, _, _, _, infos = env.step(actions)
    return {"obs": np.asarray(obs_rows, np.float32), "actions": np.asarray(act_rows, np.float32),
            "episode": np.asarray(ep_rows), "agent": np.asarray(agent_rows)}


def _fit(model, obs_norm: np.ndarray, actions: np.ndarray, epochs: int, batch: int, lr: float, seed: int) -> list[float]:
    import torch

    policy = model.policy
    opt = torch.optim.Adam(policy.parameters(), lr=lr)
    x, y = torch.as_tensor(obs_norm), torch.as_tensor(actions)
    gen = torch.Generator().manual_seed(seed)
    losses = []
    for _ in range(epochs):
        perm = torch.randperm(len(x), generator=gen)
        total = 0.0
        for s in range(0, len(x), batch):
            idx = perm[s : s + batch]
            mean = policy.get_distribution(x[idx]).distribution.mean
            loss = torch.mean((mean - y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        losses.append(total / len(x))
    return losses


def train_bc(
    scenario: str = "paper",
    episodes: int = 10,
    out: str | Path = "models/bc",
    epochs: int = 30,
    dagger: int = 0,
    dagger_episodes: int = 4,
    seed: int = 0,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    max_steps: int | None = None,
    **env_kwargs,
) -> dict:
    import torch
    from stable_baselines3 import PPO

    torch.manual_seed(seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    data = record(scenario, episodes, 0, None, max_steps, **env_kwargs)
    vec = make_vec_env(scenario, 1, **env_kwargs)
    vec.obs_rms.mean = data["obs"].mean(axis=0).astype(np.float64)
    vec.obs_rms.var = data["obs"].var(axis=0).astype(np.float64) + 1e-6
    vec.obs_rms.count = len(data["obs"])
    vec.training = False
    model = PPO("MlpPolicy", vec, seed=seed, policy_kwargs=POLICY_KWARGS, device="cpu", verbose=0)

    def normalise(obs):
        return np.clip((obs - vec.obs_rms.mean) / np.sqrt(vec.obs_rms.var + vec.epsilon), -vec.clip_obs, vec.clip_obs).astype(np.float32)

    losses = _fit(model, normalise(data["obs"]), data["actions"], epochs, batch_size, learning_rate, seed)
    rounds = [losses]
    for r in range(dagger):
        save_run(model, vec, out, {})
        more = record(scenario, dagger_episodes, 10_000 * (r + 1), LearnedPolicy(None, out), max_steps, **env_kwargs)
        data = {k: np.concatenate([data[k], more[k]]) for k in data}
        rounds.append(_fit(model, normalise(data["obs"]), data["actions"], epochs, batch_size, learning_rate, seed + r + 1))
    np.savez_compressed(out / "demos.npz", **data)
    config = {"algo": "bc", "scenario": scenario, "episodes": episodes, "epochs": epochs, "dagger": dagger,
              "dagger_episodes": dagger_episodes, "seed": seed, "samples": int(len(data["obs"])),
              "loss_first": rounds[0][0], "loss_last": rounds[-1][-1], "losses": rounds,
              "env_kwargs": env_kwargs, "max_steps": max_steps, "seconds": time.perf_counter() - t0}
    save_run(model, vec, out, config)
    vec.close()
    return config
