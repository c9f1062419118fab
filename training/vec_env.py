"""An SB3 ``VecEnv`` over K copies of the env, with parameter sharing: one row per follower.

The copies of each mixture part are one :func:`fleet_env.vector_env` (stepped on arrays, all at once).

``FleetVecEnv(n_copies=4, scenario="paper", workers=0, **env_kwargs)``: ``scenario`` is one scenario or a
mixture (``"paper,random:2,random:6"``, ``"standard"``, see :mod:`training.mixture`); copy ``k`` plays part
``k mod len(parts)`` (``n_copies`` must be at least the number of parts). Rows are the copies' followers in
order: ``num_envs`` is the sum of their follower counts, and copy k's ``follower_i`` is row
``offsets[k] + i``.

* Seeding: ``seed(s)`` (what ``PPO(..., seed=s)`` calls) makes copy k play its episode j on training seed
  ``training.mixture.episode_seed(s, k, K, j)``: distinct for every copy and episode, always in
  ``fleet_env.benchmark.TRAIN_SEEDS``, never an evaluation or benchmark seed. Without ``seed()`` the base is
  drawn at random (once, in this process). ``seeds`` (default ``TRAIN_SEEDS``) is the range every seed
  falls in; evaluation during training passes ``EVAL_SEEDS``. Fixed layouts (``paper``, ...) ignore the
  seed; their noise (conditions) does not.
* Auto-reset: on the last step of an episode the returned observation is the new episode's first one, and
  ``infos[row]["terminal_observation"]`` holds the last one; ``infos[row]["TimeLimit.truncated"]`` is True
  for every follower the env truncated (the horizon, or another vehicle's collision) and False for the
  followers it terminated (their own collision), so SB3 bootstraps exactly the rows it should.
* ``workers=W`` (W >= 2) runs the copies in W worker processes (contiguous blocks), to use both cores.

Works under ``VecNormalize`` and ``VecMonitor``. Infos per row are light (``tracking_error``, ``collision``,
plus the auto-reset keys above): the full numeric infos of every copy are the vector envs'.
"""

from __future__ import annotations

import multiprocessing as mp
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from fleet_env.seeds import TRAIN_SEEDS
from fleet_env.vector import FleetVectorEnv
from training import mixture


class _Copies:
    """Some copies (copy ids ``ids`` of ``n_total``) stepped in this process: the copies of each mixture
    part (same kwargs) are one vector env; rows stay in copy order."""

    def __init__(self, kwargs_per_copy: list[dict], ids: list[int], n_total: int, seeds: range):
        groups: dict = {}
        for j, kw in enumerate(kwargs_per_copy):
            groups.setdefault(repr(sorted(kw.items())), (kw, []))[1].append(j)
        self.groups = [(FleetVectorEnv(len(members), autoreset=False, **kw), members) for kw, members in groups.values()]
        self.n_followers = [0] * len(kwargs_per_copy)
        for venv, members in self.groups:
            for j in members:
                self.n_followers[j] = venv.n_followers
        self.offsets = np.concatenate([[0], np.cumsum(self.n_followers)]).astype(int)
        # each group's rows (n_g, N_g): member m's followers are rows offsets[j] .. offsets[j + 1] - 1
        self.group_rows = [self.offsets[np.asarray(members)][:, None] + np.arange(venv.n_followers) for venv, members in self.groups]
        self.ids, self.n_total, self.seeds = list(ids), n_total, seeds
        self.base = [0] * len(kwargs_per_copy)  # set by the first reset
        self.episode = [0] * len(kwargs_per_copy)
        self.probe = self.groups[0][0]

    def _seed(self, j: int) -> int:
        seed = mixture.episode_seed(self.base[j], self.ids[j], self.n_total, self.episode[j], self.seeds)
        self.episode[j] += 1
        return seed

    def _rows(self, out: np.ndarray, per_group: list[np.ndarray]) -> np.ndarray:
        """Scatter each group's (n_g, N_g, ...) arrays into rows in copy order."""
        for rows, arr in zip(self.group_rows, per_group):
            out[rows] = arr
        return out

    @staticmethod
    def _light(info_rows: list, rows: np.ndarray, infos: dict) -> None:
        """The light infos of a group's rows (n_g, N_g) into ``info_rows``."""
        for row, error, hit in zip(rows.ravel().tolist(), infos["tracking_error"].ravel().tolist(), infos["collision"].ravel().tolist()):
            info_rows[row] = {"tracking_error": error, "collision": hit}

    def reset(self, bases: list | None) -> tuple[np.ndarray, list[dict]]:
        """Reset every copy: from ``bases`` (one per copy), or, when None, on each copy's next seed."""
        obs_g, info_rows = [], [None] * int(self.offsets[-1])
        for (venv, members), rows in zip(self.groups, self.group_rows):
            if bases is not None:
                for j in members:
                    self.base[j], self.episode[j] = int(bases[j]), 0
            obs, infos = venv.reset_copies(range(len(members)), [self._seed(j) for j in members])
            obs_g.append(obs)
            self._light(info_rows, rows, infos)
        return self._rows(np.empty((int(self.offsets[-1]),) + obs_g[0].shape[2:], dtype=np.float32), obs_g), info_rows

    def step(self, actions: np.ndarray):
        n_rows = int(self.offsets[-1])
        obs = np.empty((n_rows,) + self.probe.single_observation_space.shape, dtype=np.float32)
        rewards, dones = np.empty(n_rows, dtype=np.float32), np.zeros(n_rows, dtype=bool)
        info_rows = [None] * n_rows
        for (venv, members), rows in zip(self.groups, self.group_rows):
            o, r, term, trunc, infos = venv.step(actions[rows])
            rewards[rows], dones[rows] = r, venv.done[:, None]
            self._light(info_rows, rows, infos)
            ended = np.flatnonzero(venv.done).tolist()
            if ended:
                for local in ended:
                    for i, row in enumerate(rows[local].tolist()):
                        info_rows[row]["terminal_observation"] = o[local, i].copy()
                        info_rows[row]["TimeLimit.truncated"] = bool(trunc[local, i] and not term[local, i])
                o, _ = venv.reset_copies(ended, [self._seed(members[local]) for local in ended])
            obs[rows] = o
        return obs, rewards, dones, info_rows


def _worker(conn, kwargs_per_copy: list[dict], ids: list[int], n_total: int, seeds: range) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole process group: the parent ends the run
    copies = _Copies(kwargs_per_copy, ids, n_total, seeds)
    try:
        while True:
            cmd, arg = conn.recv()
            if cmd == "reset":
                conn.send(copies.reset(arg))
            elif cmd == "step":
                conn.send(copies.step(arg))
            elif cmd == "getattr":
                conn.send(getattr(copies.probe, arg))
            elif cmd == "close":
                break
    finally:
        conn.close()


class FleetVecEnv(VecEnv):
    def __init__(self, n_copies: int = 4, scenario="paper", workers: int = 0, seeds: range = TRAIN_SEEDS, **env_kwargs):
        if not isinstance(n_copies, int) or isinstance(n_copies, bool) or n_copies < 1:
            raise ValueError(f"n_copies must be a positive integer, got {n_copies!r}")
        if not isinstance(workers, int) or workers < 0 or workers == 1 or workers > n_copies:
            raise ValueError(f"workers must be 0 (in process) or 2..n_copies, got {workers!r}")
        self.parts = mixture.parse(scenario, **env_kwargs)
        if n_copies < len(self.parts):
            raise ValueError(f"n_copies = {n_copies} is fewer than the mixture's {len(self.parts)} parts "
                             f"({mixture.label(self.parts)}): some would never be played")
        self.copy_kwargs = [self.parts[k % len(self.parts)].kwargs for k in range(n_copies)]
        probes = {p.label: FleetVectorEnv(1, **p.kwargs) for p in self.parts}
        self.copy_labels = [self.parts[k % len(self.parts)].label for k in range(n_copies)]
        counts = [probes[lab].n_followers for lab in self.copy_labels]
        self.offsets = np.concatenate([[0], np.cumsum(counts)]).astype(int)
        probe = probes[self.parts[0].label]
        self.agents = list(probe.possible_agents)  # the first part's (a single scenario: every copy's)
        self.observation_layout = probe.observation_layout  # {term: slice} (the same for every part)
        modes = {probes[lab].action_map.mode for lab in probes}
        if len(modes) > 1:
            raise ValueError(f"the mixture's parts map actions differently ({sorted(modes)}); one policy needs one action.mode")
        self.action_map = probe.action_map  # (:mod:`fleet_env.actions`; the same mode for every part)
        self.n_followers = counts[0]
        self.n_copies = n_copies
        self.env_kwargs = dict(env_kwargs, scenario=mixture.label(self.parts))
        self.workers = workers
        if workers:
            ctx = mp.get_context("spawn")
            # contiguous blocks of copies per worker: their rows concatenate back in order
            self._split = [b.tolist() for b in np.array_split(np.arange(n_copies), workers)]
            self._pipes, self._procs = [], []
            for ids in self._split:
                parent, child = ctx.Pipe()
                args = (child, [self.copy_kwargs[k] for k in ids], ids, n_copies, seeds)
                proc = ctx.Process(target=_worker, args=args, daemon=True)
                proc.start()
                child.close()
                self._pipes.append(parent)
                self._procs.append(proc)
        else:
            self._local = _Copies(self.copy_kwargs, list(range(n_copies)), n_copies, seeds)
        self._actions = None
        self._started = False
        self._unseeded_base = int(np.random.default_rng().integers(len(seeds)))  # if seed() is never called
        super().__init__(int(self.offsets[-1]), probe.single_observation_space, probe.single_action_space)

    # ------------------------------------------------------------------ copies <-> rows
    def _copy_bases(self) -> list | None:
        """Each copy's base seed: the one ``seed(s)`` set (the same for all: episode_seed spreads them), one
        drawn at construction on a first reset without a seed, else None (every copy goes on with its
        next seed)."""
        s = self._seeds[0] if self._seeds else None
        if s is None and not self._started:
            s = self._unseeded_base
        self._started = True
        return None if s is None else [int(s)] * self.n_copies

    @staticmethod
    def _gather(parts: list):
        """Concatenate the workers' results (arrays and info lists), in worker order = row order."""
        return [np.concatenate(col) if isinstance(col[0], np.ndarray) else sum(col, []) for col in zip(*parts)]

    def reset(self):
        bases = self._copy_bases()
        if self.workers:
            for pipe, ids in zip(self._pipes, self._split):
                pipe.send(("reset", None if bases is None else [bases[k] for k in ids]))
            obs, infos = self._gather([p.recv() for p in self._pipes])
        else:
            obs, infos = self._local.reset(bases)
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
            off = self.offsets
            for pipe, ids in zip(self._pipes, self._split):
                pipe.send(("step", self._actions[off[ids[0]] : off[ids[-1] + 1]]))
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
            value = getattr(self._local.probe, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise NotImplementedError("FleetVecEnv copies are configured at construction")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        raise NotImplementedError("FleetVecEnv does not forward method calls")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
