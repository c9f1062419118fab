"""``fleet_env/Follower-v4``: the single-agent view of the fleet.

``follower_0`` is the learner; every other follower is driven by ``others`` (a policy with ``reset(seed)``
and ``act(observations, infos)`` over the parallel env; default: the expert controller of
:mod:`fleet_env.control.expert`, oracle perception), made as ``others(parallel_env)`` if it is a class. The
observation and action spaces are follower_0's; the reward is its reward; the episode ends when the
ParallelEnv's does: terminated when follower_0 is in the contact that ends it, truncated when another
vehicle's contact or the horizon ends it. ``info["expert_action"]`` is the expert's action for the
observation returned with it (oracle perception; on every step, the last included, so every info has the
same keys, as Minari's ``DataCollector`` needs), for imitation learning.
Keyword arguments go to :func:`fleet_env.parallel_env`
(``scenario``, ``scenario_options``, ``reward``, ...).

Its spec's ``max_episode_steps`` is ``paper``'s horizon (1,400 steps: :data:`fleet_env.FOLLOWER_HORIZON`), so
``gymnasium.make`` wraps it in Gymnasium's ``TimeLimit``; an episode whose own horizon is longer (another
scenario, a larger ``max_steps``) is then truncated there: give ``gymnasium.make(..., max_episode_steps=N)``
(``env.unwrapped.par.max_steps`` after a reset is that episode's own horizon).

Version history: v2 with the env's v2 (target path in the observation, actuator limits, the reworked
leader and targets); v1 with the env's v1 reward and per-agent termination; v0 the initial release.
"""

from __future__ import annotations

import gymnasium as gym

LEARNER = "follower_0"


class FollowerEnv(gym.Env):
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, scenario="paper", render_mode: str | None = None, others=None, **overrides):
        from fleet_env.control.expert import ExpertPolicy
        from fleet_env.parallel import FleetParallelEnv

        self.par = FleetParallelEnv(scenario=scenario, render_mode=render_mode, **overrides)
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=self.par.metadata["render_fps"])
        self.observation_space = self.par.observation_space(LEARNER)
        self.action_space = self.par.action_space(LEARNER)
        others = ExpertPolicy if others is None else others
        self.expert = others(self.par) if isinstance(others, type) else others
        if not (callable(getattr(self.expert, "act", None)) and callable(getattr(self.expert, "reset", None))):
            raise ValueError(f"others must be a policy with reset() and act(observations, infos), got {type(self.expert).__name__}")
        # the expert's action for the learner's current observation, in info["expert_action"] (imitation
        # data); the other followers' expert labels it when it is the expert, else an expert of its own
        self.labeler = self.expert if isinstance(self.expert, ExpertPolicy) else ExpertPolicy(self.par)
        self._obs = self._infos = None
        self._next = {}
        self._ended = False

    def _label(self, obs: dict, infos: dict) -> dict:
        """infos[LEARNER] with ``expert_action``; keeps the others' actions for the next step."""
        others = {a: o for a, o in obs.items() if a != LEARNER}
        if self.labeler is self.expert:
            self._next = self.expert.act(obs, infos)
        else:
            self._next = self.expert.act(others, infos) if others else {}
            self._next[LEARNER] = self.labeler.act({LEARNER: obs[LEARNER]}, infos)[LEARNER]
        return dict(infos[LEARNER], expert_action=self._next[LEARNER])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        # the parallel env draws from its own generator, seeded from this env's one on the first reset
        if seed is not None or self.par._np_random is None:
            seed = int(self.np_random.integers(2**31 - 1)) if seed is None else seed
        self._obs, self._infos = self.par.reset(seed=seed, options=options)
        self._ended = False
        self.expert.reset()
        if self.labeler is not self.expert:
            self.labeler.reset()
        return self._obs[LEARNER], self._label(self._obs, self._infos)

    def step(self, action):
        if self._obs is None:
            if self._ended:
                raise RuntimeError("step() called after the episode ended (terminated or truncated); call reset() first")
            raise RuntimeError("step() called before reset()")
        actions = {a: act for a, act in self._next.items() if a != LEARNER}
        actions[LEARNER] = action
        obs, rewards, terms, truncs, infos = self.par.step(actions)
        self._obs, self._infos = obs, infos
        info = self._label(obs, infos)
        if terms[LEARNER] or truncs[LEARNER]:
            self._obs, self._ended = None, True
        return obs[LEARNER], rewards[LEARNER], terms[LEARNER], truncs[LEARNER], info

    def render(self):
        return self.par.render()

    def close(self) -> None:
        self.par.close()
