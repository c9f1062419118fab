"""PPO with parameter sharing over the followers, on one scenario or a mixture (``fleet-env train ppo``).

From scratch: ``copies`` env copies (default: two per mixture part, at least 4), ``n_steps`` per row,
MLP 128x128 for actor and critic, the floored VecNormalize on observations and rewards. Evaluation every
``eval_every`` transitions on one copy of every part, on evaluation seeds (``fleet_env.benchmark.EVAL_SEEDS``,
never a training or benchmark seed); checkpoints, the run's config, the VecNormalize statistics,
``monitor.csv`` (training episode returns) and ``eval/evaluations.npz`` saved in ``out``.

From a BC run (``init_from``), so that fine-tuning keeps what BC learned:

* the observation scaling of the BC run is kept fixed (:class:`training.common.FrozenStats`);
* the exploration std starts at ``init_std`` (default 0.1 of the action range's half-width; from scratch
  the default is SB3's 1);
* a critic warm-up of ``critic_warmup`` transitions with the actor frozen, at ``warmup_lr`` (the value net
  starts untrained, and its first advantages would otherwise push the actor anywhere);
* then actor and critic together, at the (small) ``learning_rate`` given;
* optionally a BC term: ``bc_steps`` regression steps on the BC run's demonstrations (``demos.npz``, kept
  beside it by ``fleet-env train bc``) after every PPO update, at ``bc_lr``.
"""

from __future__ import annotations

import importlib.util
import json
import math
import pickle
import shutil
import time
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

from fleet_env._validate import UsageError
from training import mixture
from training.common import EVAL_SEEDS, POLICY_KWARGS, FlooredVecNormalize, FrozenStats, make_vec_env, save_run


class SameEpisodesEval(EvalCallback):
    """EvalCallback that replays the same evaluation episodes every time (the eval env is re-seeded before
    each evaluation), so that evaluations, and the checkpoint selection, compare like with like."""

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            self.eval_env.seed(0)
        return super()._on_step()


def select_best(out: Path) -> int | None:
    """Copy the checkpoint (model and its VecNormalize statistics) of the evaluation with the best mean
    return into ``out``; returns its step, or None when no evaluation was made."""
    path = out / "eval" / "evaluations.npz"
    if not path.exists():
        return None
    ev = np.load(path)
    steps, mean = ev["timesteps"], ev["results"].mean(axis=1)
    for k in np.argsort(-mean, kind="stable"):  # the best evaluation that has its checkpoint
        model = out / "checkpoints" / f"rl_model_{int(steps[k])}_steps.zip"
        stats = out / "checkpoints" / f"rl_model_vecnormalize_{int(steps[k])}_steps.pkl"
        if model.exists() and stats.exists():
            shutil.copy(model, out / "model.zip")
            shutil.copy(stats, out / "vecnormalize.pkl")
            return int(steps[k])
    return None


class BCTerm(BaseCallback):
    """After every PPO update, ``steps`` regression steps of the actor's mean action towards the expert's
    labels (the BC run's demonstrations, observations already scaled), with an optimiser of its own: the BC
    term that keeps the fine-tuned policy near what BC learned while PPO improves it. Idle while the actor
    is frozen (critic warm-up)."""

    def __init__(self, obs_norm, actions, steps: int, batch: int, lr: float, seed: int):
        super().__init__()
        self.x, self.y = torch.as_tensor(obs_norm), torch.as_tensor(actions)
        self.steps, self.batch, self.lr = steps, batch, lr
        self.gen = torch.Generator().manual_seed(seed)
        self.opt = None

    def _init_callback(self) -> None:
        if self.opt is None:
            self.opt = torch.optim.Adam(_actor_params(self.model.policy)[:-1], lr=self.lr)

    def _on_rollout_start(self) -> None:
        policy = self.model.policy
        if not policy.action_net.weight.requires_grad or self.model.num_timesteps == 0:
            return
        for _ in range(self.steps):
            idx = torch.randint(len(self.x), (self.batch,), generator=self.gen)
            loss = torch.mean((policy.get_distribution(self.x[idx]).distribution.mean - self.y[idx]) ** 2)
            self.opt.zero_grad()
            loss.backward()
            self.opt.step()
        self.logger.record("train/bc_loss", float(loss.detach()))

    def _on_step(self) -> bool:
        return True


def _constant(value: float):
    return lambda _progress: value


def _actor_params(policy):
    return list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters()) + [policy.log_std]


def train_ppo(
    scenario="paper",
    timesteps: int = 200_000,
    out: str | Path = "out/train/ppo",
    copies: int | None = None,
    workers: int = 0,
    seed: int = 0,
    init_from: str | Path | None = None,
    eval_every: int = 50_000,
    eval_episodes: int = 1,
    progress: bool = True,
    n_steps: int = 256,
    batch_size: int = 1024,
    n_epochs: int = 5,
    learning_rate: float = 3e-4,
    ent_coef: float = 0.0,
    init_std: float | None = None,
    critic_warmup: int = 0,
    warmup_lr: float = 3e-4,
    bc_steps: int = 0,
    bc_lr: float = 1e-4,
    select: bool = True,
    **env_kwargs,
) -> dict:
    """PPO from scratch or fine-tuned from ``init_from``; returns the run's config (also ``config.json``).

    With ``select`` the run folder's ``model.zip`` / ``vecnormalize.pkl`` are the checkpoint with the best
    mean evaluation return (evaluation seeds only; :func:`select_best`); the last one is in ``final/``."""
    try:  # every check before any work
        if init_from is not None:
            init_from = Path(init_from)
            if not (init_from / "model.zip").exists():
                raise ValueError(f"no trained model at {init_from} (expected {init_from / 'model.zip'})")
        for name, value in (("timesteps", timesteps), ("n_steps", n_steps), ("batch_size", batch_size), ("n_epochs", n_epochs), ("eval_every", eval_every)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if init_std is not None and not init_std > 0:
            raise ValueError(f"init_std must be positive, got {init_std!r}")
        demos = None
        if init_from is not None and bc_steps:
            demos = init_from / "demos.npz"
            if not demos.exists():
                raise ValueError(f"a BC term needs the BC run's demonstrations, {demos} is missing (rerun fleet-env train bc)")
        parts = mixture.parse(scenario, **env_kwargs)
        copies = max(4, 2 * len(parts)) if copies is None else copies
        if copies < len(parts):
            raise ValueError(f"--copies {copies} is fewer than the mixture's {len(parts)} parts")
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    out = Path(out)
    for old in ("eval", "checkpoints", "final"):  # an earlier run's evaluations must not be selected from
        shutil.rmtree(out / old, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    base = make_vec_env(scenario, copies, workers, normalize=False, monitor=str(out / "monitor.csv"), **env_kwargs)
    vec = FlooredVecNormalize(base, norm_obs=True, norm_reward=True, clip_obs=10.0)
    tb = str(out / "tb") if importlib.util.find_spec("tensorboard") else None
    if init_from is not None:
        model = PPO.load(init_from / "model.zip", env=vec, device="cpu", tensorboard_log=tb,
                         custom_objects={"n_steps": n_steps, "batch_size": batch_size, "n_epochs": n_epochs,
                                         "learning_rate": learning_rate, "ent_coef": ent_coef})
        if (init_from / "vecnormalize.pkl").exists():
            with open(init_from / "vecnormalize.pkl", "rb") as fh:
                rms = pickle.load(fh).obs_rms  # the observation scaling the policy was trained with, kept
            frozen = FrozenStats(shape=rms.mean.shape)
            frozen.mean, frozen.var, frozen.count = rms.mean, rms.var, rms.count
            vec.obs_rms = frozen
        with torch.no_grad():
            model.policy.log_std.fill_(math.log(0.1 if init_std is None else init_std))
        model.set_random_seed(seed)
    else:
        model = PPO("MlpPolicy", vec, seed=seed, n_steps=n_steps, batch_size=batch_size, n_epochs=n_epochs,
                    learning_rate=learning_rate, gamma=0.99, gae_lambda=0.95, ent_coef=ent_coef,
                    policy_kwargs=dict(POLICY_KWARGS, log_std_init=math.log(1.0 if init_std is None else init_std)), tensorboard_log=tb, device="cpu", verbose=0)
    vec.seed(seed)
    eval_base = make_vec_env(scenario, len(parts), normalize=False, seeds=EVAL_SEEDS, **env_kwargs)
    eval_env = FlooredVecNormalize(eval_base, training=False, norm_reward=False, clip_obs=10.0)
    eval_env.seed(0)
    every = max(1, eval_every // vec.num_envs)
    callbacks = [
        SameEpisodesEval(eval_env, n_eval_episodes=eval_episodes * eval_env.num_envs, eval_freq=every, log_path=str(out / "eval"),
                     best_model_save_path=None, deterministic=True, verbose=0),
        CheckpointCallback(save_freq=every, save_path=str(out / "checkpoints"), save_vecnormalize=True),
    ]
    if demos is not None:
        data = np.load(demos)
        x = vec._normalize_obs(data["obs"], vec.obs_rms).astype(np.float32)
        callbacks.append(BCTerm(x, data["actions"], bc_steps, batch_size, bc_lr, seed))
    t0 = time.perf_counter()
    warm = min(critic_warmup, timesteps) if init_from is not None else 0
    if warm:
        for p in _actor_params(model.policy):
            p.requires_grad_(False)
        model.lr_schedule = _constant(warmup_lr)  # the critic starts from scratch: its own, larger rate
        model.learn(warm, callback=callbacks, progress_bar=progress, reset_num_timesteps=False)
        for p in _actor_params(model.policy):
            p.requires_grad_(True)
        model.lr_schedule = _constant(learning_rate)
    model.learn(timesteps - warm, callback=callbacks, progress_bar=progress, reset_num_timesteps=init_from is None and not warm)
    elapsed = time.perf_counter() - t0
    selected = select_best(out) if select else None
    config = {"algo": "ppo", "scenario": mixture.label(parts), "timesteps": timesteps, "copies": copies, "rows": vec.num_envs,
              "workers": workers, "seed": seed, "init_from": str(init_from) if init_from else None, "n_steps": n_steps,
              "batch_size": batch_size, "n_epochs": n_epochs, "learning_rate": learning_rate, "ent_coef": ent_coef,
              "init_std": init_std, "critic_warmup": warm, "warmup_lr": warmup_lr if warm else None,
              "bc_steps": bc_steps if init_from else 0, "bc_lr": bc_lr if init_from and bc_steps else None, "env_kwargs": env_kwargs,
              "seconds": elapsed, "transitions_per_second": timesteps / elapsed,
              "selected_checkpoint": selected}
    save_run(model, vec, out / "final", config)  # the last weights
    if selected is None:
        save_run(model, vec, out, config)
    else:
        (out / "config.json").write_text(json.dumps(config, indent=2, default=str))
    vec.close()
    eval_env.close()
    return config
