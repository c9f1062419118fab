"""fleet_env: leader-follower formations of car-like vehicles (Vilca, Adouane, Mezouar, IEEE T-ITS 2018).

* ``fleet_env.parallel_env(scenario="paper", render_mode=None, **overrides)``: PettingZoo ParallelEnv;
* ``fleet_env.env(...)``: the same as an AEC env;
* ``fleet_env.vector_env(num_envs, scenario="paper", **overrides)``: many copies stepped together on arrays
  (:mod:`fleet_env.vector`);
* ``gymnasium.make("fleet_env/Follower-v4")``: single-agent view (follower_0 learns, the others are the expert).

Modules: :mod:`fleet_env.vehicle` (kinematics, eq. (1)), :mod:`fleet_env.world` (pymunk world),
:mod:`fleet_env.sensors` (lidar), :mod:`fleet_env.formation` (targets, SFR, leader limits),
:mod:`fleet_env.control` (Lyapunov law, limit cycles), :mod:`fleet_env.leader`, :mod:`fleet_env.scenarios`,
:mod:`fleet_env.metrics`.
"""

from fleet_env._version import __version__


def parallel_env(scenario="paper", render_mode: str | None = None, **overrides):
    """The PettingZoo ParallelEnv (see :class:`fleet_env.parallel.FleetParallelEnv` for the spaces and options).

    ``scenario``: a name (``paper``, ``random``, ``corridor``, ``slalom``, ``curves``), a built
    :class:`fleet_env.scenarios.Scenario`, or a spec object with ``n_followers`` and ``build(rng)``."""
    from fleet_env.parallel import FleetParallelEnv

    return FleetParallelEnv(scenario=scenario, render_mode=render_mode, **overrides)


def env(scenario="paper", render_mode: str | None = None, **overrides):
    """The AEC version of :func:`parallel_env` (``pettingzoo.utils.parallel_to_aec``); each action is
    checked as it arrives, so a rejected one is never buffered and the env stays usable."""
    from fleet_env._aec import checked_aec

    return checked_aec(parallel_env(scenario=scenario, render_mode=render_mode, **overrides))


def vector_env(num_envs: int, scenario="paper", **overrides):
    """``num_envs`` copies of :func:`parallel_env` stepped together on arrays (copies, followers, ...); see
    :mod:`fleet_env.vector` for seeding, auto-reset and infos."""
    from fleet_env.vector import FleetVectorEnv

    return FleetVectorEnv(num_envs, scenario, **overrides)


def unwrap(env):
    """The fleet_env env (single or vector) inside ``env``: wrappers are followed through ``.env`` (PettingZoo,
    SuperSuit, Gymnasium) and the single-follower view through ``.par``; ValueError for anything else."""
    seen = env
    while not hasattr(env, "engine"):
        inner = getattr(env, "env", None) or getattr(env, "par", None)
        if inner is None or inner is env:
            raise ValueError(f"not a fleet_env environment (nor a wrapper of one): {type(seen).__name__}")
        env = inner
    return env


_SUBMODULES = ("actions", "benchmark", "conditions", "config", "control", "engine", "formation", "gym_env", "gym_vector", "leader", "metrics",
               "parallel", "render", "reproduce", "rollout", "scenarios", "seeds", "sensors", "suites", "terms", "vector", "vehicle", "world")


def __getattr__(name: str):
    """Submodules on first use (``help(fleet_env.parallel.FleetParallelEnv)`` after ``import fleet_env``)."""
    if name in _SUBMODULES:
        import importlib

        return importlib.import_module(f"fleet_env.{name}")
    raise AttributeError(f"module 'fleet_env' has no attribute {name!r}")


#: Follower-v4's ``max_episode_steps``: the horizon of its default scenario, ``paper`` (1,400 steps), so Gymnasium's
#: TimeLimit applies; for a scenario with longer episodes give ``gymnasium.make(..., max_episode_steps=N)``.
FOLLOWER_HORIZON = 1400


def _register() -> None:
    import gymnasium

    if "fleet_env/Follower-v4" not in gymnasium.registry:
        gymnasium.register(id="fleet_env/Follower-v4", entry_point="fleet_env.gym_env:FollowerEnv",
                           vector_entry_point="fleet_env.gym_vector:FollowerVectorEnv", max_episode_steps=FOLLOWER_HORIZON)


_register()

__all__ = ["__version__", "env", "parallel_env", "unwrap", "vector_env"]
