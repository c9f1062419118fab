"""PPO with parameter sharing over the followers (``fleet-env train ppo``).

Defaults (documented in the README): 4 env copies (8 rows on ``paper``), n_steps = 256 per row, batch 256,
5 epochs, lr 3e-4, gamma 0.99, GAE 0.95, MLP 128x128 for actor and critic, VecNormalize on observations
and rewards. Evaluation every ``eval_every`` transitions on held-out seeds (``EVAL_SEED_BASE``), checkpoints,
the run's config, the VecNormalize statistics and ``monitor.csv`` (episode returns) saved in ``out``.
"""

from __future__ import annotations

import importlib.util
import pickle
import time
from pathlib import Path

from training.common import EVAL_SEED_BASE, POLICY_KWARGS, make_vec_env, save_run


def train_ppo(
    scenario: str = "paper",
    timesteps: int = 200_000,
    out: str | Path = "models/ppo",
    copies: int = 4,
    workers: int = 0,
    seed: int = 0,
    init_from: str | Path | None = None,
    eval_every: int = 50_000,
    eval_episodes: int = 2,
    progress: bool = True,
    n_steps: int = 256,
    batch_size: int = 256,
    n_epochs: int = 5,
    learning_rate: float = 3e-4,
    **env_kwargs,
) -> dict:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    base = make_vec_env(scenario, copies, workers, normalize=False, **env_kwargs)
    base = VecMonitor(base.venv, filename=str(out / "monitor.csv"))  # episode returns for the learning curve
    vec = VecNormalize(base, norm_obs=True, norm_reward=True, clip_obs=10.0)
    tb = str(out / "tb") if importlib.util.find_spec("tensorboard") else None
    if init_from is not None:
        init_from = Path(init_from)
        model = PPO.load(init_from / "model.zip", env=vec, device="cpu", tensorboard_log=tb,
                         custom_objects={"n_steps": n_steps, "batch_size": batch_size, "n_epochs": n_epochs, "learning_rate": learning_rate})
        if (init_from / "vecnormalize.pkl").exists():
            with open(init_from / "vecnormalize.pkl", "rb") as fh:
                vec.obs_rms = pickle.load(fh).obs_rms  # the observation scaling the policy was trained with
        model.set_random_seed(seed)
    else:
        model = PPO("MlpPolicy", vec, seed=seed, n_steps=n_steps, batch_size=batch_size, n_epochs=n_epochs,
                    learning_rate=learning_rate, gamma=0.99, gae_lambda=0.95, policy_kwargs=POLICY_KWARGS,
                    tensorboard_log=tb, device="cpu", verbose=0)
    vec.seed(seed)
    eval_env = VecNormalize(make_vec_env(scenario, 1, normalize=False, **env_kwargs), training=False, norm_reward=False, clip_obs=10.0)
    eval_env.seed(EVAL_SEED_BASE)
    every = max(1, eval_every // vec.num_envs)
    callbacks = [
        EvalCallback(eval_env, n_eval_episodes=eval_episodes, eval_freq=every, log_path=str(out / "eval"),
                     best_model_save_path=None, deterministic=True, verbose=0),
        CheckpointCallback(save_freq=every, save_path=str(out / "checkpoints"), save_vecnormalize=True),
    ]
    t0 = time.perf_counter()
    model.learn(timesteps, callback=callbacks, progress_bar=progress, reset_num_timesteps=init_from is None)
    elapsed = time.perf_counter() - t0
    config = {"algo": "ppo", "scenario": scenario, "timesteps": timesteps, "copies": copies, "workers": workers,
              "seed": seed, "init_from": str(init_from) if init_from else None, "n_steps": n_steps,
              "batch_size": batch_size, "n_epochs": n_epochs, "learning_rate": learning_rate, "env_kwargs": env_kwargs,
              "seconds": elapsed, "transitions_per_second": timesteps / elapsed}
    save_run(model, vec, out, config)
    vec.close()
    return config
