"""What PPO and behaviour cloning share: the vectorised env, the policy network, saving and loading."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from fleet_env._files import write_atomic
from fleet_env.actions import ActionMap
from fleet_env.seeds import EVAL_SEEDS
from training.model_files import env_info, floored_std, load_model, save_model, scale
from training.vec_env import FleetVecEnv

#: Evaluation during training uses seeds from here on: above the training seeds and below the benchmark's
#: held-out seeds (fleet_env.benchmark).
EVAL_SEED_BASE = EVAL_SEEDS.start

#: The policy network of every learned follower (SB3's MlpPolicy with these layers).
POLICY_KWARGS = {"net_arch": {"pi": [128, 128], "vf": [128, 128]}}

#: Observation scaling floor: no dimension's std is taken below this share of the width of its bounds
#: (``high - low`` of the observation space), so an in-bounds value the data never showed (a wall on a beam
#: that always read max_range) is at most 1 / OBS_STD_FLOOR = 50 stds from the mean before the clip at 10,
#: never thousands. With an expert that tracks well the floor is also above the data's spread of e_x, e_y
#: (0.8 m against ~0.2 m) and cos e_theta: those inputs are then scaled in physical units rather than by the
#: data (about 4x smaller); the committed models were trained so (each model's floor is saved with it).
OBS_STD_FLOOR = 0.02


def std_floor(space) -> np.ndarray:
    """The per-dimension std floor of an observation Box (see :data:`OBS_STD_FLOOR`)."""
    return (OBS_STD_FLOOR * (space.high.astype(np.float64) - space.low.astype(np.float64))).astype(np.float64)


class FrozenStats(RunningMeanStd):
    """Running statistics that no longer update: fine-tuning keeps the observation scaling a model was
    trained with (a drifting scaling would change what every input means to it)."""

    def update(self, arr) -> None:
        pass


class FlooredVecNormalize(VecNormalize):
    """SB3's VecNormalize with a per-dimension floor on the observation std (``self.std_floor``, see
    :data:`OBS_STD_FLOOR`), so a dimension that barely varied in the data cannot blow its readings up;
    its statistics are saved in the model's JSON (:func:`training.model_files.normalizer_json`), so
    ``bc:`` / ``ppo:`` policies scale exactly as in training."""

    def __init__(self, venv, **kwargs):
        super().__init__(venv, **kwargs)
        self.std_floor = std_floor(venv.observation_space)

    def _normalize_obs(self, obs, obs_rms):
        return scale(obs, obs_rms.mean, obs_rms.var, self.epsilon, self.std_floor, self.clip_obs)

    def _unnormalize_obs(self, obs, obs_rms):
        return obs * floored_std(obs_rms.var, self.epsilon, self.std_floor) + obs_rms.mean


def make_vec_env(scenario, copies: int, workers: int = 0, normalize: bool = True, monitor: str | None = None, seeds=None, **env_kwargs):
    """FleetVecEnv (one scenario or a mixture) under VecMonitor (episode returns to ``monitor`` if given)
    and, with ``normalize``, the floored VecNormalize of observations and rewards."""
    if seeds is not None:
        env_kwargs["seeds"] = seeds
    env = VecMonitor(FleetVecEnv(copies, scenario, workers=workers, **env_kwargs), filename=monitor)
    return FlooredVecNormalize(env, norm_obs=True, norm_reward=True, clip_obs=10.0) if normalize else env


def save_run(model, vec_norm, out: Path, config: dict, algo: str | None = None) -> None:
    """The model (its policy and observation scaling, :mod:`training.model_files`) and ``config.json`` in
    ``out``, each file written under a temporary name and renamed."""
    algo = algo or config.get("algo") or "ppo"
    save_model(out, model.policy, vec_norm, algo, env_info(model.get_env() or vec_norm))
    write_atomic(Path(out) / "config.json", json.dumps(config, indent=2, default=str))


class LearnedPolicy:
    """A trained follower (PPO or BC, saved by this package) behind the ExpertPolicy interface."""

    def __init__(self, env, path: str | Path):
        """``env`` is accepted for the common policy interface (its observation size is checked against the
        model's); the model carries its own spaces."""
        path = Path(path)
        saved = load_model(path)
        self.policy, self.normalizer, self.meta = saved.policy, saved.normalizer, saved.meta
        self._path, self._size = path, int(np.prod(self.policy.observation_space.shape))
        have = _observation_size(env)
        if have is not None and have != self._size:
            raise ValueError(self._mismatch(have))
        self._env = _fleet_env(env)  # (its action mapping: a model acts in its own, converted to the env's)
        self._mode = self.meta["env"]["action_mode"]
        layout = self.meta["env"].get("observation_layout", {})
        self._own = {name: layout[name][0] for name in ("speed", "steering") if name in layout}
        self._own_map = None  # (the env's ActionMap, the model's mode's mapping for it): see _converted

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, observations, infos=None):
        """{agent: action} for the single env's dicts; actions (num_envs, N, 2) for a vector env's arrays."""
        if not isinstance(observations, dict):
            obs = np.asarray(observations, dtype=np.float32)
            return self._predict(obs.reshape(-1, obs.shape[-1])).reshape(obs.shape[:-1] + (2,))
        agents = list(observations)
        if not agents:
            return {}
        actions = self._predict(np.stack([observations[a] for a in agents]).astype(np.float32))
        return {a: actions[i] for i, a in enumerate(agents)}

    def _mismatch(self, have: int) -> str:
        return (f"the model at {self._path} takes observations of {self._size} values, the env gives {have}: "
                "make the env with the observation config the model was trained with (its config.json)")

    def _predict(self, obs: np.ndarray) -> np.ndarray:
        if obs.shape[-1] != self._size:
            raise ValueError(self._mismatch(obs.shape[-1]))
        raw = obs
        if self.normalizer is not None:
            obs = self.normalizer(obs).astype(np.float32)
        actions, _ = self.policy.predict(obs, deterministic=True)
        return self._converted(np.clip(actions, -1.0, 1.0).astype(np.float32), raw)

    def _converted(self, actions: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """``actions`` of the model's action mode as the env's: the same commands (:mod:`fleet_env.actions`;
        both modes give the same applied command), from the observation's own speed and steering."""
        target = None if self._env is None else self._env.action_map
        if target is None or target.mode == self._mode:
            return actions
        if len(self._own) != 2:
            raise ValueError(f"the model at {self._path} acts in action.mode {self._mode!r} and its observation layout "
                             f"names no speed and steering: it cannot act in an env whose mode is {target.mode!r}")
        v_prev, g_prev = obs[:, self._own["speed"]].astype(float), obs[:, self._own["steering"]].astype(float)
        own = self._own_map
        if own is None or own[0] is not target:  # the model's mapping for this env's vehicle and step, built once per env mapping
            own = self._own_map = (target, ActionMap(target.params, target.dt, self._mode))
        v, gamma = own[1].commands(actions, v_prev, g_prev)
        return target.actions(v, gamma, v_prev, g_prev)


def _fleet_env(env):
    """The fleet_env env inside ``env`` (a wrapper of one, or a FleetVecEnv), or None (no env, another env)."""
    import fleet_env

    if env is None:
        return None
    try:
        return fleet_env.unwrap(env)
    except ValueError:
        return env if hasattr(env, "action_map") else None  # (a FleetVecEnv has one)


def _observation_size(env) -> int | None:
    """The values in one follower's observation in ``env`` (a single, AEC, vector or Gymnasium env), or None
    where it has no observation space to read."""
    single = getattr(env, "single_observation_space", None)
    if single is None:
        space = getattr(env, "observation_space", None)
        agents = getattr(env, "possible_agents", None)
        single = space(agents[0]) if callable(space) and agents else space
    shape = getattr(single, "shape", None)
    return int(np.prod(shape)) if shape else None
