"""PPO with parameter sharing over the followers, on one scenario or a mixture (``fleet-env train ppo``).

From scratch: ``copies`` env copies (default: two per mixture part, at least 4), ``n_steps`` per row,
MLP 128x128 for actor and critic, the floored VecNormalize on observations and rewards. Evaluation every
``eval_every`` transitions on one copy of every part, on evaluation seeds (``fleet_env.benchmark.EVAL_SEEDS``,
never a training or benchmark seed), each followed by a checkpoint; the run's config, ``monitor.csv``
(training episode returns), ``evaluations.npz`` and the checkpoints saved in ``out/runs/K`` (see
:func:`train_ppo`), the selected model in ``out``. Every file is data (safetensors, JSON, npz, CSV: no
pickle) written under a temporary name and renamed.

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
import io
import json
import math
import time
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import ResultsWriter
from stable_baselines3.common.vec_env import sync_envs_normalization

from fleet_env._files import signals_deferred, write_atomic
from fleet_env._validate import UsageError
from training import mixture, run_folder
from training.common import EVAL_SEEDS, POLICY_KWARGS, FlooredVecNormalize, FrozenStats, make_vec_env
from training.model_files import META, WEIGHTS, env_info, load_model, restore_normalizer, save_model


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


class Checkpoints(BaseCallback):
    """Every ``every`` transitions: the same evaluation episodes (the eval env re-seeded each time, so that
    evaluations and the checkpoint selection compare like with like), appended to the run's
    ``evaluations.npz``, and a checkpoint (:func:`save_checkpoint`). Ends the run at the next step once
    ``stop`` (a :class:`training.run_folder.StopRequest`) has been requested."""

    def __init__(self, run: Path, eval_env, episodes: int, every: int, stop, info: dict):
        super().__init__()
        self.run, self.eval_env, self.episodes, self.every, self.stop, self.info = run, eval_env, episodes, every, stop, info
        self.history = {k: list(v) for k, v in _evaluations(run).items()}  # a resumed run goes on with its own
        self._next = None

    def _on_step(self) -> bool:
        if self._next is None:
            self._next = (self.num_timesteps // self.every + 1) * self.every
        if self.num_timesteps >= self._next:
            self._next += self.every
            self.evaluate()
            save_checkpoint(self.model, self.run, self.info)
        return not self.stop.requested

    def evaluate(self) -> None:
        sync_envs_normalization(self.training_env, self.eval_env)
        self.eval_env.seed(0)
        follow = _EpisodeTracking(self.eval_env)
        rewards, lengths = evaluate_policy(self.model, self.eval_env, n_eval_episodes=self.episodes, deterministic=True,
                                           return_episode_rewards=True, warn=False, callback=follow)
        earlier = len(self.history["timesteps"])
        for key, value in (("timesteps", self.num_timesteps), ("results", rewards), ("ep_lengths", lengths),
                           ("tracking_error", follow.error), ("collided", follow.collided), ("copy", follow.copy)):
            if key not in self.history:  # (a run resumed from before these were recorded: NaN / -1 for its evaluations)
                fill = np.nan if key == "tracking_error" else (False if key == "collided" else -1)
                self.history[key] = [[fill] * len(value) for _ in range(earlier)]
            self.history[key].append(value)
        buf = io.BytesIO()
        np.savez(buf, **{k: np.asarray(v) for k, v in self.history.items()})
        write_atomic(self.run / "evaluations.npz", buf.getvalue())
        self.logger.record("eval/mean_reward", float(np.mean(rewards)))


class _EpisodeTracking:
    """evaluate_policy's callback: each follower-episode's mean tracking error, whether it collided and its
    env copy, in the order the episodes end (the order of evaluate_policy's returns)."""

    def __init__(self, eval_env):
        inner = eval_env.unwrapped
        self.offsets = np.asarray(inner.offsets)
        n = int(self.offsets[-1])
        self._sum, self._steps, self._hit = np.zeros(n), np.zeros(n), np.zeros(n, dtype=bool)
        self.error, self.collided, self.copy = [], [], []

    def __call__(self, local: dict, _globals: dict) -> None:
        i, info = local["i"], local["info"]
        self._sum[i] += info["tracking_error"]
        self._steps[i] += 1
        self._hit[i] |= bool(info["collision"])
        if local["done"]:
            self.error.append(self._sum[i] / self._steps[i])
            self.collided.append(bool(self._hit[i]))
            self.copy.append(int(np.searchsorted(self.offsets, i, side="right") - 1))
            self._sum[i], self._steps[i], self._hit[i] = 0.0, 0.0, False


def _evaluations(run: Path) -> dict:
    path = run / "evaluations.npz"
    if not path.exists():
        return {"timesteps": [], "results": [], "ep_lengths": []}
    with np.load(path) as ev:  # (allow_pickle is off: arrays only)
        return {k: ev[k].tolist() for k in ev.files}


def save_checkpoint(model, run: Path, info: dict) -> Path:
    """``run/checkpoints/STEP/``: the model (model.json + policy.safetensors, the normaliser's full
    statistics), the optimiser's state dict (``optimizer.pt``, read back with ``weights_only=True``) and
    ``state.json`` (the step), state.json last: a checkpoint counts once it has one."""
    step = int(model.num_timesteps)
    folder = run / "checkpoints" / str(step)
    save_model(folder, model.policy, model.get_vec_normalize_env(), "ppo", info)
    buf = io.BytesIO()
    torch.save(model.policy.optimizer.state_dict(), buf)
    write_atomic(folder / "optimizer.pt", buf.getvalue())
    write_atomic(folder / "state.json", json.dumps({"num_timesteps": step, "n_updates": int(model._n_updates)}))
    return folder


def checkpoints(run: Path) -> dict[int, Path]:
    """The complete checkpoints of a run, {step: folder}."""
    out = {}
    for folder in (run / "checkpoints").glob("*"):
        if folder.name.isdigit() and (folder / "state.json").exists():
            out[int(folder.name)] = folder
    return dict(sorted(out.items()))


def select_best(out: Path, run: Path) -> int | None:
    """Copy the model of the run's checkpoint with the best mean evaluation return into ``out``; returns its
    step, or None when no evaluation was made."""
    ev = _evaluations(run)
    if not ev["timesteps"]:
        return None
    steps, mean = np.asarray(ev["timesteps"]), np.asarray(ev["results"]).mean(axis=1)
    have = checkpoints(run)
    for k in np.argsort(-mean, kind="stable"):  # the best evaluation that has its checkpoint
        folder = have.get(int(steps[k]))
        if folder is not None:
            copy_model(folder, out)
            return int(steps[k])
    return None


def copy_model(src: Path, dst: Path) -> None:
    """The model files of folder ``src`` into ``dst`` (weights first, model.json last, signals held)."""
    data = [(name, (src / name).read_bytes()) for name in (WEIGHTS, META)]
    dst.mkdir(parents=True, exist_ok=True)
    with signals_deferred():
        for name, raw in data:
            write_atomic(dst / name, raw)


def _runs(out: Path) -> list[int]:
    return sorted(int(p.name) for p in (out / "runs").glob("*") if p.name.isdigit())


def train_ppo(
    scenario="paper",
    timesteps: int | None = 200_000,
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
    overwrite: bool = False,
    resume: bool = False,
    **env_kwargs,
) -> dict:
    """PPO from scratch or fine-tuned from ``init_from``; returns the run's config (also ``config.json``).

    Each run is ``out/runs/K`` (K = 1, 2, ... : a later run never touches an earlier one's files): its
    config (written first), ``monitor.csv``, ``evaluations.npz``, ``checkpoints/STEP/`` and ``final/`` (the
    last weights). At the end ``out``'s model files are the run's checkpoint with the best mean evaluation
    return (evaluation seeds only; :func:`select_best`), else its last weights. ``resume``: the latest run
    goes on from its last checkpoint with its own settings (``timesteps``, if given, is the new total).
    SIGINT / SIGTERM end the run at the next step: a checkpoint of that state is written and the model in
    ``out`` is left as it was (:class:`training.run_folder.Interrupted` says so)."""
    args = {k: v for k, v in locals().items() if k not in ("out", "progress", "overwrite", "resume", "env_kwargs")}
    args.update(env_kwargs)
    try:  # every check before any work
        out = run_folder.claim(out, "ppo", overwrite or resume)
        if resume:
            previous = _runs(out)
            if not previous:
                raise ValueError(f"--resume: {out} holds no PPO run to resume (no runs/K/config.json)")
            run = out / "runs" / str(previous[-1])
            saved = json.loads((run / "config.json").read_text())
            have = checkpoints(run)
            if not have:
                raise ValueError(f"--resume: run {run} has no checkpoint yet: start it again instead")
            start_step = max(have)
            args = dict(saved["args"], **({"timesteps": timesteps} if timesteps is not None else {}))
            if isinstance(args["timesteps"], int) and args["timesteps"] <= start_step:
                raise ValueError(f"--resume: the run's last checkpoint is at {start_step} transitions; --timesteps {args['timesteps']} "
                                 "is no more: give a larger total")
        else:
            run, start_step = out / "runs" / str((_runs(out) or [0])[-1] + 1), 0
        args = _checked(args)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    a = args
    env_kwargs = {k: v for k, v in a.items() if k not in _ARGS}
    with run_folder.StopRequest() as stop:  # (from the first file written: a signal during setup ends the run cleanly too)
        run.mkdir(parents=True, exist_ok=True)
        record = {"algo": "ppo", "args": a, "status": "running", "resumed_from": start_step or None}
        write_atomic(run / "config.json", json.dumps(record, indent=2, default=str))
        parts = mixture.parse(a["scenario"], **env_kwargs)
        base = make_vec_env(a["scenario"], a["copies"], a["workers"], normalize=False, **env_kwargs)
        base.results_writer = ResultsWriter(str(run / "monitor.csv"), header={"t_start": base.t_start}, override_existing=not resume)
        vec = FlooredVecNormalize(base, norm_obs=True, norm_reward=True, clip_obs=10.0)
        model = _model(vec, a, str(run / "tb") if importlib.util.find_spec("tensorboard") else None)
        info = env_info(vec)
        if resume:
            folder = have[start_step]
            ckpt = load_model(folder)
            model.policy.load_state_dict(ckpt.policy.state_dict())
            model.policy.optimizer.load_state_dict(torch.load(folder / "optimizer.pt", map_location="cpu", weights_only=True))
            restore_normalizer(vec, ckpt.meta["normalizer"], observations_only=False)
            model.num_timesteps = start_step
            model._n_updates = json.loads((folder / "state.json").read_text())["n_updates"]
        vec.seed(a["seed"] + start_step)  # (a resumed run plays on from other training seeds)
        eval_base = make_vec_env(a["scenario"], len(parts), normalize=False, seeds=EVAL_SEEDS, **env_kwargs)
        eval_env = FlooredVecNormalize(eval_base, training=False, norm_reward=False, clip_obs=10.0)
        callbacks = [Checkpoints(run, eval_env, a["eval_episodes"] * eval_env.num_envs, a["eval_every"], stop, info)]
        if a["init_from"] is not None and a["bc_steps"]:
            data = np.load(Path(a["init_from"]) / "demos.npz")
            x = vec._normalize_obs(data["obs"], vec.obs_rms).astype(np.float32)
            callbacks.append(BCTerm(x, data["actions"], a["bc_steps"], a["batch_size"], a["bc_lr"], a["seed"]))
        t0 = time.perf_counter()
        warm = min(a["critic_warmup"], a["timesteps"]) if a["init_from"] is not None else 0
        if warm > start_step and not stop.requested:
            for p in _actor_params(model.policy):
                p.requires_grad_(False)
            model.lr_schedule = _constant(a["warmup_lr"])  # the critic starts from scratch: its own, larger rate
            model.learn(warm - model.num_timesteps, callback=callbacks, progress_bar=progress, reset_num_timesteps=False)
            for p in _actor_params(model.policy):
                p.requires_grad_(True)
            model.lr_schedule = _constant(a["learning_rate"])
        if not stop.requested and a["timesteps"] > model.num_timesteps:
            model.learn(a["timesteps"] - model.num_timesteps, callback=callbacks, progress_bar=progress, reset_num_timesteps=False)
        elapsed = time.perf_counter() - t0
        if stop.requested:
            kept = save_checkpoint(model, run, info)
            write_atomic(run / "config.json", json.dumps(dict(record, status="interrupted"), indent=2, default=str))
            vec.close()
            eval_env.close()
            raise run_folder.Interrupted(f"{stop.requested}: stopped at {model.num_timesteps} transitions; kept the checkpoint {kept} "
                                         f"(go on with --resume); the model in {out} is unchanged")
    with signals_deferred():  # the run's end is written whole (a signal now acts once it is)
        save_model(run / "final", model.policy, vec, "ppo", info)  # the last weights
        selected = select_best(out, run) if a["select"] else None
        if selected is None:
            copy_model(run / "final", out)
    done = time.perf_counter() - t0
    config = {"algo": "ppo", "run": str(run.relative_to(out)), "scenario": mixture.label(parts), **{k: a[k] for k in _ARGS if k != "scenario"},
              "critic_warmup": warm, "warmup_lr": a["warmup_lr"] if warm else None, "bc_steps": a["bc_steps"] if a["init_from"] else 0,
              "bc_lr": a["bc_lr"] if a["init_from"] and a["bc_steps"] else None, "rows": vec.num_envs, "env_kwargs": env_kwargs,
              "resumed_from": start_step or None, "seconds": elapsed, "transitions_per_second": (model.num_timesteps - start_step) / max(done, 1e-9),
              "selected_checkpoint": selected}
    write_atomic(run / "config.json", json.dumps(dict(record, status="done", result=config), indent=2, default=str))
    write_atomic(out / "config.json", json.dumps(config, indent=2, default=str))
    vec.close()
    eval_env.close()
    return config


#: train_ppo's own settings (the rest of a run's ``args`` are env keyword arguments)
_ARGS = ("scenario", "timesteps", "copies", "workers", "seed", "init_from", "eval_every", "eval_episodes", "n_steps", "batch_size", "n_epochs",
         "learning_rate", "ent_coef", "init_std", "critic_warmup", "warmup_lr", "bc_steps", "bc_lr", "select")


def _checked(a: dict) -> dict:
    """The run's settings checked (ValueError naming the setting), with the defaults filled in."""
    a = dict(a)
    a["timesteps"] = 200_000 if a["timesteps"] is None else a["timesteps"]
    for name in ("timesteps", "n_steps", "batch_size", "n_epochs", "eval_every", "eval_episodes"):
        value = a[name]
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    if a["init_std"] is not None and not a["init_std"] > 0:
        raise ValueError(f"init_std must be positive, got {a['init_std']!r}")
    if a["init_from"] is not None:
        a["init_from"] = str(a["init_from"])
        load_model(a["init_from"])  # a missing, pickled or broken model is refused here (ModelFileError is a ValueError)
        if a["bc_steps"] and not (Path(a["init_from"]) / "demos.npz").exists():
            raise ValueError(f"a BC term needs the BC run's demonstrations, {Path(a['init_from']) / 'demos.npz'} is missing (rerun fleet-env train bc)")
    parts = mixture.parse(a["scenario"], **{k: v for k, v in a.items() if k not in _ARGS})
    a["copies"] = max(4, 2 * len(parts)) if a["copies"] is None else a["copies"]
    if a["copies"] < len(parts):
        raise ValueError(f"--copies {a['copies']} is fewer than the mixture's {len(parts)} parts")
    return a


def _model(vec, a: dict, tb: str | None):
    """The PPO learner of the run's settings ``a``: from scratch, or with the weights and the (frozen)
    observation scaling of ``a["init_from"]``."""
    std = a["init_std"]
    kwargs = dict(POLICY_KWARGS)
    saved = None
    if a["init_from"] is not None:
        saved = load_model(a["init_from"])
        kwargs["net_arch"] = saved.meta["architecture"]["net_arch"]
    model = PPO("MlpPolicy", vec, seed=a["seed"], n_steps=a["n_steps"], batch_size=a["batch_size"], n_epochs=a["n_epochs"],
                learning_rate=a["learning_rate"], gamma=0.99, gae_lambda=0.95, ent_coef=a["ent_coef"],
                policy_kwargs=dict(kwargs, log_std_init=math.log((1.0 if saved is None else 0.1) if std is None else std)),
                tensorboard_log=tb, device="cpu", verbose=0)
    if saved is not None:
        state = saved.policy.state_dict()
        state["log_std"] = model.policy.log_std.detach().clone()  # the exploration std starts at init_std
        model.policy.load_state_dict(state)
        if saved.normalizer is not None:  # the observation scaling the policy was trained with, kept
            vec.obs_rms = FrozenStats(shape=vec.obs_rms.mean.shape)
            restore_normalizer(vec, saved.meta["normalizer"], observations_only=True)
    return model
