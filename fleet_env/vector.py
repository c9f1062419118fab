"""``fleet_env.vector_env(num_envs, scenario, **overrides)``: many copies of the env stepped together.

Arrays throughout, copies first: ``reset(seed)`` -> ``(obs, infos)`` with ``obs`` of shape (num_envs, N, D);
``step(actions)`` with ``actions`` (num_envs, N, 2) -> ``(obs, rewards, terminations, truncations, infos)``:
rewards, terminations and truncations (num_envs, N) arrays, ``infos`` a dict of arrays with the copy axis
first (the single env's info names: ``target_pose`` (num_envs, N, 3), ``tracking_error`` (num_envs, N),
``reward_tracking`` (num_envs, N), ..., ``formation`` (num_envs, N, 2), ``obstacle_ellipses``
(num_envs, N, M, 5) with zero rows beyond each copy's ``n_obstacles`` (num_envs,), ...).

* Seeding: ``reset(seed=s)`` seeds copy k with ``s + k``; copy k then behaves exactly as
  ``fleet_env.parallel_env`` reset with ``seed=s + k`` (same observations, rewards, ends and infos) until
  its episode ends, and its later episodes as that env's later ``reset()`` calls (its generator goes on).
  A list of seeds gives each copy its own (None: that copy goes on with its generator; random at its first
  reset).
* Auto-reset (``autoreset=True``, the default; Gymnasium's same-step mode, as SB3 expects): on the step
  where copy k's episode ends, its rewards, terminations and truncations are the ended episode's, its
  row of ``obs`` and of every info leaf is already the new episode's first; the ended episode's last
  observation is ``infos["final_obs"][k]`` and its infos ``infos["final_info"]`` (rows where
  ``infos["_final_obs"]`` is True). With ``autoreset=False`` (Gymnasium's disabled mode) an ended copy
  stays ``done`` until :meth:`reset_copies`; it is stepped on with the others, and its outputs mean nothing
  until then.
* Contacts: the copies share pymunk Spaces, 32 to one (:class:`fleet_env.world.SharedSpace`: collision
  categories keep them apart; each copy's shapes sit where they would alone, so its contacts are its own).
  Kinematics, the leaders, sensors, observations, rewards and infos run on all copies at once
  (:mod:`fleet_env.engine`).
* Bad actions raise ValueError before anything moves: a non-finite one naming the copy and the agent, a
  batch of the wrong shape or not numeric naming the shape expected.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from fleet_env import actions as act
from fleet_env import config as cfgmod
from fleet_env._version import ENV_NAME
from fleet_env.engine import Engine
from fleet_env.seeds import check_seed


class FleetVectorEnv:
    """``num_envs`` copies of ``scenario`` (see the module docstring)."""

    metadata = {"name": ENV_NAME, "autoreset_mode": AutoresetMode.SAME_STEP}  # (the module docstring says what it means here)
    render_mode = None  # the copies are not rendered; render one with fleet_env.parallel_env(render_mode=...)

    def __init__(self, num_envs: int, scenario="paper", autoreset: bool = True, **overrides):
        if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if not isinstance(autoreset, bool):
            raise ValueError(f"autoreset must be True or False, got {autoreset!r}")
        self.config = cfgmod.env_config(scenario, overrides, "vector_env")
        self.engine = Engine(self.config, int(num_envs))
        self.num_envs = int(num_envs)
        self.autoreset = autoreset
        self.n_followers = self.engine.n_followers
        self.possible_agents = [f"follower_{i}" for i in range(self.n_followers)]
        self.observation_layout = self.engine.layout
        low, high = self.engine.obs_low, self.engine.obs_high
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        shape = (self.num_envs, self.n_followers)
        self.observation_space = spaces.Box(np.broadcast_to(low, shape + low.shape), np.broadcast_to(high, shape + high.shape), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape + (2,), dtype=np.float32)
        self.single_state_space = spaces.Box(self.engine.state_low, self.engine.state_high, dtype=np.float32)
        self.done = np.ones(self.num_envs, dtype=bool)  # every copy waits for its first reset
        self.episode = np.zeros(self.num_envs, dtype=int)  # episodes started per copy
        self._last = None  # (obs, infos) of the last step or reset

    params = property(lambda self: self.engine.params, doc="The vehicle model (the scenario's after reset).")
    dt = property(lambda self: self.engine.dt, doc="The step [s].")
    action_map = property(lambda self: self.engine.action_map, doc="The mapping of actions to commands (:mod:`fleet_env.actions`).")

    def _name(self, c: int, i: int) -> str:
        return f"copy {c}, {self.possible_agents[i]}"

    # ------------------------------------------------------------------ episodes
    def reset(self, seed=None, options: dict | None = None):
        """Reset every copy: copy k from ``seed + k`` (an int), ``seed[k]`` (a sequence), or on with
        its generator (None). ``options`` is accepted and unused. Returns ``(obs, infos)``."""
        return self.reset_copies(range(self.num_envs), self._seeds(seed))

    def _seeds(self, seed) -> list:
        K = self.num_envs
        if seed is None:
            return [None] * K
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            return [check_seed(seed) + k for k in range(K)]
        seeds = list(seed) if isinstance(seed, (list, tuple, range, np.ndarray)) else None
        if seeds is None or len(seeds) != K:
            raise ValueError(f"seed must be None, an int >= 0 or {K} of them (or None), got {seed!r}")
        return [check_seed(s, f"seed[{k}]") for k, s in enumerate(seeds)]

    def reset_copies(self, copies, seeds=None):
        """Reset the copies ``copies`` (from ``seeds``, one per copy, None: on with its generator) and
        return every copy's ``(obs, infos)``: the reset copies' first ones, the others' from their last
        step (nothing else is recomputed or drawn). Every copy and seed is checked before any copy is
        reset: a call that raises changes nothing."""
        copies = list(copies)
        if not all(isinstance(c, (int, np.integer)) and not isinstance(c, (bool, np.bool_)) for c in copies):
            raise ValueError(f"copies must be integers, got {copies!r}")
        ids = np.asarray(copies, dtype=int)
        seeds = [None] * len(ids) if seeds is None else list(seeds)
        if len(seeds) != len(ids):
            raise ValueError(f"reset_copies needs one seed per copy: {len(ids)} copies, {len(seeds)} seeds")
        if len(ids) == 0:
            return self._last
        for c in ids.tolist():
            if not 0 <= c < self.num_envs:
                raise ValueError(f"copy {c} does not exist (num_envs = {self.num_envs})")
        if len(set(ids.tolist())) != len(ids):
            raise ValueError(f"reset_copies names a copy twice: {ids.tolist()}")
        seeds = [check_seed(s, f"the seed of copy {c}") for c, s in zip(ids.tolist(), seeds)]
        layouts = [self.engine.draw_layout(c, s) for c, s in zip(ids.tolist(), seeds)]  # every layout built before any copy changes
        for c, layout in zip(ids.tolist(), layouts):
            self.engine.reset_copy(c, layout=layout)
            self.done[c] = False
            self.episode[c] += 1
        if len(ids) == self.num_envs and (ids == np.arange(self.num_envs)).all():
            out = self.engine.output(None, first=True)
            self._last = out.obs, out.infos
        else:
            first = self.engine.output(ids, first=True)
            obs = self._last[0].copy()
            obs[ids] = first.obs
            self._last = obs, _merge_rows(self._last[1], first.infos, ids)
        return self._last

    def step(self, actions):
        """One step of every copy (see the module docstring for auto-reset)."""
        waiting = np.flatnonzero(self.episode == 0) if not self.autoreset else np.flatnonzero(self.done)
        if len(waiting):
            raise RuntimeError(f"copies {waiting.tolist()} have ended (or were never reset); call reset() (or reset_copies())")
        arr = act.check_batch(actions, (self.num_envs, self.n_followers, 2), self._name)
        out = self.engine.step(arr)
        obs, infos = out.obs, out.infos
        ended = np.flatnonzero(out.done & ~self.done)  # (with autoreset=False, copies already done stay so)
        self.done[ended] = True
        self._last = obs, infos
        if len(ended) and self.autoreset:
            mask = np.zeros(self.num_envs, dtype=bool)
            mask[ended] = True
            final = dict(final_obs=obs.copy(), _final_obs=mask, final_info=infos, _final_info=mask.copy())
            obs, infos = self.reset_copies(ended)
            infos = dict(infos, **final)
        return obs, out.reward, out.terminated, out.truncated, infos

    def state(self) -> np.ndarray:
        """Every copy's global state (num_envs, D) (:mod:`fleet_env.state`)."""
        return self.engine.state(None)

    def copy_view(self, c: int) -> "CopyView":
        """Copy ``c`` seen as one env (read-only: ``leader``, ``world``, ``scenario``, ``params``, ``dt``,
        ``agents``, ``max_steps``), for :class:`fleet_env.metrics.EpisodeRecorder`."""
        return CopyView(self, c)

    def close(self) -> None:
        pass


class CopyView:
    """One copy of a :class:`FleetVectorEnv`, with the attributes of the single env that read its state."""

    def __init__(self, venv: FleetVectorEnv, c: int):
        self.engine, self._venv, self._c = venv.engine, venv, c

    leader = property(lambda self: self.engine.copies[self._c].leader)
    world = property(lambda self: self.engine.copies[self._c].world)
    scenario = property(lambda self: self.engine.copies[self._c].scenario)
    max_steps = property(lambda self: int(self.engine.copies[self._c].max_steps))
    params = property(lambda self: self.engine.params)
    dt = property(lambda self: self.engine.dt)
    action_map = property(lambda self: self.engine.action_map)
    agents = property(lambda self: [] if self._venv.done[self._c] else list(self._venv.possible_agents))


#: Infos shared by the fleet (the same for every agent of a copy): copy-level arrays in the batch.
FLEET_KEYS = ("step", "reconfiguring", "route_progress", "leader_done", "leader_pose", "formation", "n_obstacles")


def agent_infos(b: dict, c: int, agents) -> dict:
    """Copy ``c``'s infos as the single env gives them, {agent: {name: number or fixed-shape array}}, from
    a batch of numeric infos (the fleet's entries repeated for every agent)."""
    per = [(k, v[c].tolist() if v.ndim == 2 else v[c]) for k, v in b.items() if k not in FLEET_KEYS]  # (one number per agent: Python numbers)
    fleet = {k: (b[k][c].item() if b[k].ndim == 1 else b[k][c]) for k in FLEET_KEYS}
    return {a: {**{k: rows[i] for k, rows in per}, **fleet} for i, a in enumerate(agents)}


def _merge_rows(dst: dict, src: dict, rows: np.ndarray) -> dict:
    """``dst``'s arrays with ``rows`` replaced by ``src``'s (a new dict; a wider obstacle axis, from a
    scenario whose layouts grew past their declared most, pads both with zero rows)."""
    out = {}
    for key, value in dst.items():
        new = src[key]
        if value.shape[1:] != new.shape[1:]:  # obstacle_ellipses only
            m = max(value.shape[2], new.shape[2])
            value, new = (np.pad(a, ((0, 0), (0, 0), (0, m - a.shape[2]), (0, 0))) for a in (value, new))
        value = value.copy()
        value[rows] = new
        out[key] = value
    return out
