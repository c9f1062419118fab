"""BenchMARL tasks on fleet_env: the batched :class:`fleet_env.torchrl_env.FleetTorchRLEnv` behind BenchMARL's
task interface, so an experiment needs no glue::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from fleet_env.benchmarl_task import FleetTask

    task = FleetTask.PAPER.get_task()              # or FleetTask.RANDOM.get_task({"scenario_options": {"n_followers": 4}})
    Experiment(task, MappoConfig.get_from_yaml(), MlpConfig.get_from_yaml(), critic_model_config=MlpConfig.get_from_yaml(),
               seed=0, config=ExperimentConfig.get_from_yaml()).run()

A task's config is its env's keyword arguments (:func:`fleet_env.vector_env`) with ``max_steps`` (the episode
length BenchMARL's evaluation needs; default :data:`DEFAULT_MAX_STEPS`), merged over the defaults of
:data:`DEFAULTS` (BenchMARL's yaml files are not used: ``get_task(config)`` or ``get_from_yaml()`` alike).
One group, ``follower``, with the global ``state`` for centralised critics; continuous actions only.
BenchMARL 1.5 needs TorchRL < 0.12 (give it its own venv: ``make test-benchmarl``).
"""

from __future__ import annotations

import copy
from typing import Callable

from benchmarl.environments.common import Task, TaskClass
from torchrl.data import Composite
from torchrl.envs import EnvBase

from fleet_env.torchrl_env import GROUP, FleetTorchRLEnv

DEFAULT_MAX_STEPS = 1400
#: each task's default config (env keyword arguments)
DEFAULTS = {
    "PAPER": {"scenario": "paper", "max_steps": DEFAULT_MAX_STEPS},
    "RANDOM": {"scenario": "random", "scenario_options": {"n_followers": 3}, "max_steps": DEFAULT_MAX_STEPS},
    "CORRIDOR": {"scenario": "corridor", "max_steps": 1500},
    "SLALOM": {"scenario": "slalom", "max_steps": 1800},
    "CURVES": {"scenario": "curves", "max_steps": 1500},
}


class FleetTaskClass(TaskClass):
    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None, device) -> Callable[[], EnvBase]:
        if not continuous_actions:
            raise ValueError("fleet_env's actions are continuous: use an algorithm with continuous actions")
        config = copy.deepcopy(self.config)

        def make() -> EnvBase:
            env = FleetTorchRLEnv(num_envs, device=device, **copy.deepcopy(config))
            if seed is not None:
                env.set_seed(seed)
            return env

        return make

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return int(self.config["max_steps"])

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return {GROUP: [f"{GROUP}_{i}" for i in range(env.n_agents)]}

    def _group_only(self, env: EnvBase, keep: str) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        del spec["state"]
        for key in list(spec[GROUP].keys()):
            if key != keep:
                del spec[(GROUP, key)]
        return spec

    def observation_spec(self, env: EnvBase) -> Composite:
        return self._group_only(env, "observation")

    def info_spec(self, env: EnvBase) -> Composite | None:
        return self._group_only(env, "info")

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    @staticmethod
    def env_name() -> str:
        return "fleet_env"


class FleetTask(Task):
    """fleet_env's tasks: ``FleetTask.PAPER.get_task(config)`` (``config`` merged over :data:`DEFAULTS`)."""

    PAPER = None
    RANDOM = None
    CORRIDOR = None
    SLALOM = None
    CURVES = None

    @staticmethod
    def associated_class():
        return FleetTaskClass

    def get_task(self, config: dict | None = None) -> TaskClass:
        return FleetTaskClass(name=self.name, config={**copy.deepcopy(DEFAULTS[self.name]), **(config or {})})

    def get_from_yaml(self, path: str | None = None) -> TaskClass:
        if path is not None:
            from benchmarl.environments.common import _read_yaml_config

            return self.get_task(_read_yaml_config(path))
        return self.get_task()
