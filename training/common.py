"""What PPO and behaviour cloning share: the vectorised env, the policy network, saving and loading."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from training.vec_env import FleetVecEnv

#: Evaluation during training uses seeds from here on: apart from the training copies' (0, 1, ...) and below
#: the benchmark's held-out seeds (fleet_env.benchmark.BENCHMARK_SEED_BASE).
EVAL_SEED_BASE = 500_000

#: The policy network of every learned follower (SB3's MlpPolicy with these layers).
POLICY_KWARGS = {"net_arch": {"pi": [128, 128], "vf": [128, 128]}}


def make_vec_env(scenario: str, copies: int, workers: int = 0, normalize: bool = True, **env_kwargs):
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    env = VecMonitor(FleetVecEnv(copies, scenario, workers=workers, **env_kwargs))
    return VecNormalize(env, norm_obs=True, norm_reward=True, clip_obs=10.0) if normalize else env


def save_run(model, vec_norm, out: Path, config: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model.zip")
    if vec_norm is not None:
        vec_norm.save(str(out / "vecnormalize.pkl"))
    (out / "config.json").write_text(json.dumps(config, indent=2, default=str))


class LearnedPolicy:
    """A trained follower (PPO or BC, saved by this package) behind the ExpertPolicy interface."""

    def __init__(self, env, path: str | Path):
        """``env`` is accepted for the common policy interface; the model carries its own spaces."""
        import pickle

        from stable_baselines3 import PPO

        path = Path(path)
        if not (path / "model.zip").exists():
            raise ValueError(f"no trained model at {path} (expected {path / 'model.zip'})")
        self.model = PPO.load(path / "model.zip", device="cpu")
        self.obs_rms, self.clip = None, 10.0
        if (path / "vecnormalize.pkl").exists():
            with open(path / "vecnormalize.pkl", "rb") as fh:
                vn = pickle.load(fh)
            self.obs_rms, self.clip, self.eps = vn.obs_rms, vn.clip_obs, vn.epsilon

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, observations: dict, infos=None) -> dict:
        agents = list(observations)
        if not agents:
            return {}
        obs = np.stack([observations[a] for a in agents]).astype(np.float32)
        if self.obs_rms is not None:
            obs = np.clip((obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.eps), -self.clip, self.clip).astype(np.float32)
        actions, _ = self.model.predict(obs, deterministic=True)
        actions = np.clip(actions, -1.0, 1.0).astype(np.float32)
        return {a: actions[i] for i, a in enumerate(agents)}
