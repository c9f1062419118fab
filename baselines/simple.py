"""Simple follower policies with the ExpertPolicy interface (``reset(seed=None)``, ``act(obs, infos=None)``).

All read only the observation (``env.observation_layout``) and answer in the normalised action space
(``env.action_map``, :mod:`fleet_env.actions`): {agent: action} for the single env's dicts, an array (num_envs, N, 2)
for a vector env's observations.

* :class:`PurePursuit`: steers on the arc through the virtual target (curvature 2 e_y / d^2), speed
  v_T + k_v e_x.
* :class:`Proportional`: heading toward the target proportional to the bearing, speed proportional to the
  distance ahead.
* :class:`ZeroAction`: the normalised action (0, 0): holds the command (half speed, straight, in "absolute" mode).
* :class:`RandomAction`: uniform in [-1, 1]^2 from its own generator, seeded by ``reset(seed)``.
"""

from __future__ import annotations

import numpy as np

from fleet_env import unwrap


class _ObsPolicy:
    def __init__(self, env):
        self.env = unwrap(env)
        self.layout = self.env.observation_layout
        self.params = self.env.params

    def reset(self, seed: int | None = None) -> None:
        pass

    def _fields(self, observations):
        """(agents, column getter): agents None for a vector env's (num_envs, N, D) array."""
        if not isinstance(observations, dict):
            obs = np.asarray(observations, dtype=float)
            return None, lambda name: obs[..., self.layout[name]][..., 0]
        agents = list(observations)
        obs = np.stack([np.asarray(observations[a], dtype=float) for a in agents]) if agents else np.zeros((0, 1))
        col = lambda name: obs[:, self.layout[name]][:, 0]  # noqa: E731
        return agents, col

    def _actions(self, agents, col, v, gamma):
        actions = self.env.action_map.actions(v, gamma, col("speed"), col("steering"))
        return actions if agents is None else {a: actions[i] for i, a in enumerate(agents)}


class PurePursuit(_ObsPolicy):
    """Pure pursuit of the virtual target; ``k_v`` [1/s] closes the distance ahead."""

    def __init__(self, env, k_v: float = 0.5):
        super().__init__(env)
        self.k_v = k_v

    def act(self, observations, infos=None) -> dict:
        agents, col = self._fields(observations)
        e_x, e_y, v_T = col("e_x"), col("e_y"), col("target_speed")
        d2 = np.maximum(e_x**2 + e_y**2, 1e-6)
        gamma = np.arctan(self.params.wheelbase * 2.0 * e_y / d2)
        return self._actions(agents, col, v_T + self.k_v * e_x, gamma)


class Proportional(_ObsPolicy):
    """Go to the target: gamma = k_h * bearing, v = k_d * e_x (forward only)."""

    def __init__(self, env, k_h: float = 1.0, k_d: float = 0.8):
        super().__init__(env)
        self.k_h, self.k_d = k_h, k_d

    def act(self, observations, infos=None) -> dict:
        agents, col = self._fields(observations)
        e_x, e_y = col("e_x"), col("e_y")
        return self._actions(agents, col, self.k_d * e_x, self.k_h * np.arctan2(e_y, np.abs(e_x) + 1e-9))


class ZeroAction(_ObsPolicy):
    """The normalised zero action for every agent: the command held (half speed straight ahead in "absolute" mode)."""

    def act(self, observations, infos=None):
        if not isinstance(observations, dict):
            return np.zeros(np.shape(observations)[:-1] + (2,), dtype=np.float32)
        return {a: np.zeros(2, dtype=np.float32) for a in observations}


class RandomAction(_ObsPolicy):
    """Uniform random actions from a generator seeded by :meth:`reset`."""

    def __init__(self, env):
        super().__init__(env)
        self.rng, self.rngs = np.random.default_rng(), None

    def reset(self, seed=None) -> None:
        """``seed``: an int (or None), or one per copy of a vector env (each copy draws from its own)."""
        if isinstance(seed, (list, tuple)):
            self.rng, self.rngs = None, [np.random.default_rng(s) for s in seed]
        else:
            self.rng, self.rngs = np.random.default_rng(seed), None

    def act(self, observations, infos=None):
        if not isinstance(observations, dict):
            shape = np.shape(observations)
            if self.rngs is not None and len(self.rngs) == shape[0]:
                return np.stack([g.uniform(-1.0, 1.0, shape[1:-1] + (2,)) for g in self.rngs]).astype(np.float32)
            return self.rng.uniform(-1.0, 1.0, shape[:-1] + (2,)).astype(np.float32)
        return {a: self.rng.uniform(-1.0, 1.0, 2).astype(np.float32) for a in observations}


class Offset:
    """Another policy that follows a point ``offset`` metres to the left of its target (its observed target
    and previewed path shifted in its own frame): a follower with a known, steady tracking error of about
    ``offset`` (the reward's ranking is measured with it, ``benchmarks/reward_ranking.py``)."""

    def __init__(self, policy, offset: float):
        self.policy, self.offset = policy, float(offset)
        layout = unwrap(policy.env).observation_layout
        path = layout["target_path"]
        self._columns = [layout["e_y"].start] + list(range(path.start + 1, path.stop, 2))

    def reset(self, seed=None, **kwargs) -> None:
        self.policy.reset(seed, **kwargs)

    def _shifted(self, obs):
        out = np.array(obs, dtype=np.float32)
        out[..., self._columns] += self.offset
        return out

    def act(self, observations, infos=None):
        if isinstance(observations, dict):
            return self.policy.act({a: self._shifted(o) for a, o in observations.items()}, infos)
        return self.policy.act(self._shifted(observations), infos)
