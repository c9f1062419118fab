"""Reference policies, all with one interface: ``reset(seed=None)`` and ``act(observations, infos=None)``.

``make_policy(name, env)``: ``expert`` (oracle perception), ``expert-lidar``, ``pure-pursuit``,
``proportional``, ``zero``, ``random``.
"""

from __future__ import annotations


def make_policy(name: str, env):
    from baselines.expert import ExpertPolicy
    from baselines.simple import Proportional, PurePursuit, RandomAction, ZeroAction

    makers = {
        "expert": lambda: ExpertPolicy(env, "oracle"),
        "expert-lidar": lambda: ExpertPolicy(env, "lidar"),
        "pure-pursuit": lambda: PurePursuit(env),
        "proportional": lambda: Proportional(env),
        "zero": lambda: ZeroAction(env),
        "random": lambda: RandomAction(env),
    }
    if name not in makers:
        raise ValueError(f"unknown policy {name!r}; valid policies: {sorted(makers)}")
    return makers[name]()


POLICIES = ("expert", "expert-lidar", "pure-pursuit", "proportional", "zero", "random")

__all__ = ["POLICIES", "make_policy"]
