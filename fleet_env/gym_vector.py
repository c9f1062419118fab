"""``gymnasium.make_vec("fleet_env/Follower-v4", num_envs=K)``: K copies of the single-follower view stepped
together in the batched engine (:func:`fleet_env.vector_env`), as a real :class:`gymnasium.vector.VectorEnv`.

Copy k's ``follower_0`` learns; the other followers are driven by ``others`` (a policy acting on the vector
env's arrays, ``others(vector_env)`` if it is a class; default: the expert of
:mod:`fleet_env.control.expert`, oracle perception), as in :class:`fleet_env.gym_env.FollowerEnv`, whose
copy k equals Follower-v4 reset with ``seed + k``. Spaces are ``batch_space`` of follower_0's.

Auto-reset is Gymnasium's default, next-step mode (``metadata["autoreset_mode"] = AutoresetMode.NEXT_STEP``,
which Gymnasium's observation wrappers such as ``NormalizeObservation`` require): the step a copy's
episode ends returns its last observation, reward and infos with ``terminated`` or ``truncated``; on the
next step that copy's action is ignored and it returns the new episode's first observation with reward 0
and neither flag. (Inside, the engine steps every copy at once: an ended copy takes one discarded step,
its generator's draws undone, before it is reset from its generator, so copy k still plays the episodes
Follower-v4 plays after ``reset(seed=seed + k)``.) ``max_episode_steps`` (``make_vec`` passes the spec's, as
``make`` wraps Follower-v4 in Gymnasium's TimeLimit) truncates a copy's episode after that many steps, as
TimeLimit does. Infos are the learner's: a numeric array per key with
the copy axis first (``expert_action`` included: the expert's action for the observation returned with it).
"""

from __future__ import annotations

import inspect

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space



class FollowerVectorEnv(VectorEnv):
    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, scenario="paper", others=None, max_episode_steps: int | None = None, **overrides):
        from fleet_env.control.expert import ExpertPolicy
        from fleet_env.vector import FleetVectorEnv

        self.venv = FleetVectorEnv(num_envs, scenario, autoreset=False, **overrides)
        self.num_envs = self.venv.num_envs
        self.single_observation_space = self.venv.single_observation_space
        self.single_action_space = self.venv.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        others = ExpertPolicy if others is None else others
        self.others = others(self.venv) if isinstance(others, type) else others
        if not (callable(getattr(self.others, "act", None)) and callable(getattr(self.others, "reset", None))):
            raise ValueError(f"others must be a policy with reset() and act(observations, infos), got {type(self.others).__name__}")
        # the expert's labels: the others' policy when it is the expert, else an expert of its own
        self.labeler = self.others if isinstance(self.others, ExpertPolicy) else ExpertPolicy(self.venv)
        self._next = None  # the others' actions (K, N, 2) for the observations last returned
        self._ended = np.zeros(self.num_envs, dtype=bool)  # copies whose episode ended on the last step
        # Gymnasium's TimeLimit, as make() puts around Follower-v4: a copy is truncated after this many steps
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer))
                                              or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be None or an integer >= 1, got {max_episode_steps!r}")
        self.max_episode_steps = max_episode_steps
        self._t = np.zeros(self.num_envs, dtype=int)  # steps into each copy's episode

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        obs, infos = self.venv.reset(seed=seed, options=options)
        self._ended[:] = False
        self._t[:] = 0
        for policy in self._policies():
            policy.reset()
        return obs[:, 0], self._label(obs, infos)

    def step(self, actions):
        if self._next is None:
            raise RuntimeError("step() called before reset()")
        arr = np.asarray(actions)
        if arr.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2) (one per copy), got {arr.shape}")
        dead = np.flatnonzero(self._ended)  # ended on the last step: reset now, their actions ignored (not even checked)
        full = self._next.copy()
        full[:, 0] = arr
        full[dead] = 0.0
        rngs = self.venv.engine.rngs
        drawn = [rngs[c].bit_generator.state for c in dead.tolist()]
        obs, rewards, terminations, truncations, infos = self.venv.step(full)
        if len(dead):
            for c, state in zip(dead.tolist(), drawn):
                rngs[c].bit_generator.state = state  # the discarded step's draws are undone
            obs, infos = self.venv.reset_copies(dead.tolist())
            rewards[dead], terminations[dead], truncations[dead] = 0.0, False, False
            for policy in self._policies():  # the expert forgets the avoidance state of those copies
                if "copies" in inspect.signature(policy.reset).parameters:
                    policy.reset(copies=dead.tolist())
        self._t += 1
        self._t[dead] = 0
        self._ended = self.venv.done.copy()
        if self.max_episode_steps is not None:  # (as TimeLimit: truncated at the limit, terminated or not)
            capped = self._t >= self.max_episode_steps
            truncations[capped] = True
            self._ended |= capped
        return obs[:, 0], rewards[:, 0], terminations[:, 0], truncations[:, 0], self._label(obs, infos)

    def _policies(self) -> list:
        return list({id(p): p for p in (self.others, self.labeler)}.values())

    def _label(self, obs, infos) -> dict:
        """The learner's infos with ``expert_action``; keeps the others' actions for the next step."""
        self._next = np.asarray(self.others.act(obs, infos), dtype=np.float32)
        label = self._next if self.labeler is self.others else np.asarray(self.labeler.act(obs, infos), dtype=np.float32)
        return dict(_learner(infos), expert_action=label[:, 0].copy())

    def close_extras(self, **kwargs) -> None:
        self.venv.close()


def _learner(infos: dict) -> dict:
    """The vector env's numeric infos, follower_0's column of the per-follower ones (fleet entries as they are)."""
    from fleet_env.vector import FLEET_KEYS

    return {k: (v if k in FLEET_KEYS else v[:, 0]) for k, v in infos.items()}
