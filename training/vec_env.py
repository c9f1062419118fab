"""An SB3 ``VecEnv`` over K copies of the ParallelEnv, with parameter sharing: one row per follower.

``FleetVecEnv(n_copies=4, scenario="paper", workers=0, **env_kwargs)`` has ``num_envs = K * N`` rows (N
followers per copy); row ``k * N + i`` is ``follower_i`` of copy ``k``. All followers of a copy end their
episode together (the ParallelEnv ends it for all agents), so the copy is reset as a whole.

* Seeding: ``seed(s)`` (what ``PPO(..., seed=s)`` calls) gives copy k the seed ``s + k`` at its next reset;
  later resets continue each copy's own generator, so copies differ and runs repeat.
* Auto-reset: on the last step of an episode the returned observation is the new episode's first one, and
  ``infos[row]["terminal_observation"]`` holds the last one; ``infos[row]["TimeLimit.truncated"]`` is True
  when the episode was cut by the horizon rather than ended by a collision.
* ``workers=W`` (W >= 2) runs the copies in W worker processes (contiguous blocks), to use both cores.

Works under ``VecNormalize`` and ``VecMonitor``. Infos are the ParallelEnv's per-agent infos, without the
shared ``fleet`` and ``privileged`` entries.
"""

from __future__ import annotations

import multiprocessing as mp
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from fleet_env.parallel import FleetParallelEnv

_DROP = ("fleet", "privileged")


class _Copies:
    """Some copies of the ParallelEnv, stepped in this process."""

    def __init__(self, n: int, env_kwargs: dict):
        self.envs = [FleetParallelEnv(**env_kwargs) for _ in range(n)]
        self.agents = list(self.envs[0].possible_agents)

    def _rows(self, obs: dict) -> np.ndarray:
        return np.stack([obs[a] for a in self.agents])

    @staticmethod
    def _slim(info: dict) -> dict:
        return {k: v for k, v in info.items() if k not in _DROP}

    def reset(self, seeds: list) -> tuple[np.ndarray, list[dict]]:
        obs, infos = [], []
        for env, seed in zip(self.envs, seeds):
            o, i = env.reset(seed=seed)
            obs.append(self._rows(o))
            infos += [self._slim(i[a]) for a in self.agents]
        return np.concatenate(obs), infos

    def step(self, actions: np.ndarray):
        n = len(self.agents)
        obs, rewards, dones, infos = [], [], [], []
        for k, env in enumerate(self.envs):
            acts = {a: actions[k * n + i] for i, a in enumerate(self.agents)}
            o, r, term, trunc, info = env.step(acts)
            rows = [self._slim(info[a]) for a in self.agents]
            done = term[self.agents[0]] or trunc[self.agents[0]]
            if done:
                for a, row in zip(self.agents, rows):
                    row["terminal_observation"] = o[a]
                    row["TimeLimit.truncated"] = bool(trunc[a] and not term[a])
                o, _ = env.reset()
            obs.append(self._rows(o))
            rewards += [r[a] for a in self.agents]
            dones += [done] * n
            infos += rows
        return np.concatenate(obs), np.asarray(rewards, dtype=np.float32), np.asarray(dones), infos


def _worker(conn, n: int, env_kwargs: dict) -> None:
    copies = _Copies(n, env_kwargs)
    try:
        while True:
            cmd, arg = conn.recv()
            if cmd == "reset":
                conn.send(copies.reset(arg))
            elif cmd == "step":
                conn.send(copies.step(arg))
            elif cmd == "getattr":
                conn.send(getattr(copies.envs[0], arg))
            elif cmd == "close":
                break
    finally:
        conn.close()


class FleetVecEnv(VecEnv):
    def __init__(self, n_copies: int = 4, scenario: str = "paper", workers: int = 0, **env_kwargs):
        if not isinstance(n_copies, int) or n_copies < 1:
            raise ValueError(f"n_copies must be a positive integer, got {n_copies!r}")
        if not isinstance(workers, int) or workers < 0 or workers == 1 or workers > n_copies:
            raise ValueError(f"workers must be 0 (in process) or 2..n_copies, got {workers!r}")
        env_kwargs = dict(env_kwargs, scenario=scenario)
        probe = FleetParallelEnv(**env_kwargs)
        self.agents = list(probe.possible_agents)
        self.n_followers = len(self.agents)
        self.n_copies = n_copies
        self.env_kwargs = env_kwargs
        self.workers = workers
        if workers:
            ctx = mp.get_context("spawn")
            # contiguous blocks of copies per worker: their rows concatenate back in order
            self._split = [b.tolist() for b in np.array_split(np.arange(n_copies), workers)]
            self._pipes, self._procs = [], []
            for ids in self._split:
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_worker, args=(child, len(ids), env_kwargs), daemon=True)
                proc.start()
                child.close()
                self._pipes.append(parent)
                self._procs.append(proc)
        else:
            self._local = _Copies(n_copies, env_kwargs)
        self._actions = None
        super().__init__(n_copies * self.n_followers, probe.observation_space(self.agents[0]), probe.action_space(self.agents[0]))

    # ------------------------------------------------------------------ copies <-> rows
    def _copy_seeds(self) -> list:
        n = self.n_followers
        return [self._seeds[k * n] for k in range(self.n_copies)]

    @staticmethod
    def _gather(parts: list):
        """Concatenate the workers' results (arrays and info lists), in worker order = row order."""
        return [np.concatenate(col) if isinstance(col[0], np.ndarray) else sum(col, []) for col in zip(*parts)]

    def reset(self):
        seeds = self._copy_seeds()
        if self.workers:
            for pipe, ids in zip(self._pipes, self._split):
                pipe.send(("reset", [seeds[k] for k in ids]))
            obs, infos = self._gather([p.recv() for p in self._pipes])
        else:
            obs, infos = self._local.reset(seeds)
        self.reset_infos = infos
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) + self.action_space.shape:
            raise ValueError(f"actions must have shape {(self.num_envs,) + self.action_space.shape}, got {actions.shape}")
        self._actions = actions

    def step_wait(self):
        if self.workers:
            n = self.n_followers
            for pipe, ids in zip(self._pipes, self._split):
                pipe.send(("step", np.concatenate([self._actions[k * n : (k + 1) * n] for k in ids])))
            obs, rewards, dones, infos = self._gather([p.recv() for p in self._pipes])
        else:
            obs, rewards, dones, infos = self._local.step(self._actions)
        return obs, rewards, dones, infos

    def close(self) -> None:
        if self.workers:
            for pipe in self._pipes:
                pipe.send(("close", None))
            for proc in self._procs:
                proc.join(timeout=5)

    # ------------------------------------------------------------------ VecEnv plumbing
    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        if self.workers:
            self._pipes[0].send(("getattr", attr_name))
            value = self._pipes[0].recv()
        else:
            value = getattr(self._local.envs[0], attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise NotImplementedError("FleetVecEnv copies are configured at construction")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        raise NotImplementedError("FleetVecEnv does not forward method calls")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
