"""RLlib PPO with one policy shared by every follower: the path beyond one machine (``fleet-env train rllib``).

Needs the ``rllib`` extra (``pip install torch==2.13.0 'fleet-env[rllib]'``). Ray pins its own Gymnasium
(1.2), so this extra lives in its own virtual environment, not in ``all``; ``.ci/run`` gives its test one.

* The env is :func:`fleet_env.parallel_env` behind RLlib's ``ParallelPettingZooEnv``, registered as
  ``fleet_env``; every ``follower_i`` maps to the policy ``shared`` (parameter sharing, as the SB3 path).
* ``env_runners`` sampling processes (0: sample in the driver); ``address`` an existing Ray cluster
  (``ray start --head`` on one machine, ``ray start --address=HEAD:6379`` on the others, then
  ``--address auto`` or ``HEAD:6379`` here): the env runners spread over its nodes.
* Checkpoints: ``OUT/checkpoint`` (``Algorithm.save_to_path``); ``rllib:OUT`` is then a policy for the
  benchmark (:class:`RLlibPolicy`: the shared module's mean action, deterministic).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from fleet_env._files import write_atomic
from fleet_env._validate import UsageError

POLICY = "shared"


def _env_creator(config: dict):
    import fleet_env
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    return ParallelPettingZooEnv(fleet_env.parallel_env(**config))


def build_config(scenario: str = "paper", env_runners: int = 0, train_batch: int = 2000, minibatch: int = 500, epochs: int = 5,
                 lr: float = 3e-4, seed: int = 0, runner_resources: dict | None = None, **env_kwargs):
    """The PPOConfig: the env registered as ``fleet_env``, one shared policy; ``runner_resources`` (custom Ray
    resources each env runner needs, e.g. ``{"sampler": 1}``) places the env runners on the nodes that have them."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.tune.registry import register_env

    register_env("fleet_env", _env_creator)
    return (
        PPOConfig()
        .environment("fleet_env", env_config={"scenario": scenario, **env_kwargs})
        .multi_agent(policies={POLICY}, policy_mapping_fn=lambda agent_id, episode, **kw: POLICY)
        .env_runners(num_env_runners=env_runners, custom_resources_per_env_runner=dict(runner_resources or {}))
        .training(train_batch_size_per_learner=train_batch, minibatch_size=minibatch, num_epochs=epochs, lr=lr)
        .debugging(seed=seed)
    )


def train_rllib(scenario: str = "paper", iterations: int = 10, out: str | Path = "out/train/rllib", env_runners: int = 0,
                address: str | None = None, seed: int = 0, train_batch: int = 2000, max_steps: int | None = None,
                overwrite: bool = False, runner_resources: dict | None = None) -> dict:
    """``iterations`` PPO iterations; saves ``OUT/checkpoint`` (RLlib's own format, which holds pickles:
    load ``rllib:PATH`` only from a source you trust) and ``OUT/config.json``; returns the config. ``out``
    must be new, empty or an earlier rllib run (``overwrite``: any folder; nothing in it is deleted).
    ``runner_resources``: custom Ray resources each env runner needs (see :func:`build_config`). The config
    records the cluster's nodes (``nodes``: id, address, resources) and the node each env runner ran on
    (``env_runner_nodes``; the driver's is ``driver_node``)."""
    try:
        import ray
    except ImportError:
        raise UsageError("RLlib training needs the rllib extra in a venv of its own (Ray pins gymnasium 1.2): make test-rllib builds .venv-rllib/") from None
    for name, value in (("iterations", iterations), ("train_batch", train_batch)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise UsageError(f"{name} must be a positive integer, got {value!r}")
    if isinstance(env_runners, bool) or not isinstance(env_runners, int) or env_runners < 0:
        raise UsageError(f"env_runners must be an integer >= 0, got {env_runners!r}")
    runner_resources = dict(runner_resources or {})
    for name, amount in runner_resources.items():
        if not (isinstance(name, str) and name and isinstance(amount, (int, float)) and not isinstance(amount, bool) and 0 < amount < 1e6):
            raise UsageError(f"runner resources are NAME=AMOUNT with a positive amount, got {name!r}={amount!r}")
    if runner_resources and not env_runners:
        raise UsageError("runner resources place env runners: give --env-runners >= 1 with them")
    env_kwargs = {"max_steps": max_steps} if max_steps else {}
    try:
        import fleet_env

        fleet_env.parallel_env(scenario, **env_kwargs)  # a bad scenario or option fails here, in one line
    except (TypeError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    from training.run_folder import claim

    out = claim(out, "rllib-ppo", overwrite)
    out.mkdir(parents=True, exist_ok=True)
    from training.run_folder import Interrupted, StopRequest

    with StopRequest() as stop:  # SIGINT / SIGTERM: the run ends after the iteration under way
        # address None: a new local Ray ("local"), never a cluster a `ray start` left behind on this machine
        ray.init(address=address or "local", include_dashboard=False, ignore_reinit_error=True, log_to_driver=False)
        t0 = time.perf_counter()
        algo = build_config(scenario, env_runners, train_batch, min(train_batch, 500), seed=seed, runner_resources=runner_resources,
                            **env_kwargs).build_algo()
        runner_nodes = sorted(set(algo.env_runner_group.foreach_env_runner(lambda runner: ray.get_runtime_context().get_node_id(),
                                                                            local_env_runner=False))) if env_runners else []
        returns = []
        for _ in range(iterations):
            if stop.requested:
                break
            result = algo.train()
            returns.append(float(result.get("env_runners", {}).get("episode_return_mean", float("nan"))))
        path = _save_checkpoint(algo, out, "interrupted-checkpoint" if stop.requested else "checkpoint")
        algo.stop()
        if stop.requested:
            raise Interrupted(f"{stop.requested}: stopped after {len(returns)} of {iterations} iterations; kept {path}; "
                              f"{out / 'checkpoint'} and {out / 'config.json'} are as they were")
    nodes = [{"id": n["NodeID"], "address": n["NodeManagerAddress"], "resources": n["Resources"]} for n in ray.nodes() if n["Alive"]]
    config = {"algo": "rllib-ppo", "scenario": scenario, "iterations": iterations, "env_runners": env_runners, "address": address,
              "runner_resources": runner_resources, "seed": seed, "train_batch": train_batch, "max_steps": max_steps,
              "episode_return_mean": returns, "checkpoint": str(path), "seconds": time.perf_counter() - t0,
              "nodes": nodes, "driver_node": ray.get_runtime_context().get_node_id(), "env_runner_nodes": runner_nodes}
    write_atomic(out / "config.json", json.dumps(config, indent=2, default=str))
    return config


def _save_checkpoint(algo, out: Path, name: str) -> Path:
    """RLlib's checkpoint into ``out/name``, written into a temporary folder beside it and swapped in (the one
    it replaces, this command's own earlier output, is removed after the swap), signals held meanwhile."""
    import shutil
    import tempfile

    from fleet_env._files import signals_deferred

    target = out / name
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=out))
    try:
        algo.save_to_path(str(tmp.resolve()))
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)  # (our own temporary folder)
        raise
    with signals_deferred():
        old = out / f".{name}-old-{tmp.name}"
        if target.exists():
            target.rename(old)
        tmp.rename(target)
        shutil.rmtree(old, ignore_errors=True)
    return target.resolve()


class RLlibPolicy:
    """A follower trained by :func:`train_rllib` (its run folder or checkpoint) behind the common policy
    interface: the shared module's mean action for each observation. RLlib's checkpoints hold pickles,
    which can run code when loaded: load one only from a source you trust."""

    def __init__(self, env, path: str | Path):
        try:
            from ray.rllib.core.rl_module.rl_module import RLModule
        except ImportError:
            raise UsageError("rllib:PATH policies need the rllib extra in a venv of its own (Ray pins gymnasium 1.2): make test-rllib builds .venv-rllib/") from None
        path = Path(path)
        ckpt = path / "checkpoint" if (path / "checkpoint").exists() else path
        module_dir = ckpt / "learner_group" / "learner" / "rl_module" / POLICY
        if not module_dir.exists():
            raise UsageError(f"no RLlib module at {module_dir} (a run folder of `fleet-env train rllib`, or its checkpoint)")
        self.module = RLModule.from_checkpoint(str(module_dir))

    def reset(self, seed=None) -> None:
        pass

    def act(self, observations, infos=None):

        if isinstance(observations, dict):
            agents = list(observations)
            actions = self._mean(np.stack([observations[a] for a in agents]))
            return {a: actions[i] for i, a in enumerate(agents)}
        obs = np.asarray(observations)
        return self._mean(obs.reshape(-1, obs.shape[-1])).reshape(obs.shape[:-1] + (2,))

    def _mean(self, obs: np.ndarray) -> np.ndarray:
        import torch

        with torch.no_grad():
            out = self.module.forward_inference({"obs": torch.as_tensor(obs, dtype=torch.float32)})
        mean = out["action_dist_inputs"][:, :2].numpy()  # (mean, log std) of the diagonal Gaussian
        return np.clip(mean, -1.0, 1.0).astype(np.float32)
