"""Reference policies, all with one interface: ``reset(seed=None)`` and ``act(observations, infos=None)``.

``make_policy(name, env)`` builds one from the registry (:mod:`baselines.registry`): ``expert`` (oracle
perception), ``expert-lidar``, ``pure-pursuit``, ``proportional``, ``zero``, ``random``; importing
:mod:`training` adds the trained followers ``bc:PATH`` / ``ppo:PATH`` (a run folder of ``fleet-env train``).
``POLICIES`` is the tuple of the names registered here.
"""

from __future__ import annotations

from baselines.registry import describe, make_policy, names, register, register_prefix


def _expert(perception: str):
    def make(env):
        from fleet_env.control.expert import ExpertPolicy

        return ExpertPolicy(env, perception)

    return make


def _simple(cls_name: str):
    def make(env):
        from baselines import simple

        return getattr(simple, cls_name)(env)

    return make


register("expert", _expert("oracle"), "the paper's expert: Lyapunov target reaching + limit cycles on the true obstacle ellipses")
register("expert-lidar", _expert("lidar"), "the expert with ellipses fitted to its own lidar scan")
register("pure-pursuit", _simple("PurePursuit"), "pure pursuit of the virtual target (no avoidance)")
register("proportional", _simple("Proportional"), "steer toward the target, speed from the distance ahead")
register("zero", _simple("ZeroAction"), "the action (0, 0): half speed, straight")
register("random", _simple("RandomAction"), "uniform random actions")

POLICIES = tuple(names())

__all__ = ["POLICIES", "describe", "make_policy", "names", "register", "register_prefix"]
