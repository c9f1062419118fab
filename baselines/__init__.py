"""Reference policies, all with one interface: ``reset(seed=None)`` and ``act(observations, infos=None)``.

``make_policy(name, env)``: ``expert`` (oracle perception), ``expert-lidar``, ``pure-pursuit``,
``proportional``, ``zero``, ``random``, and trained followers ``ppo:PATH`` / ``bc:PATH`` (a run folder of
``fleet-env train``).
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
    kind, _, path = name.partition(":")
    if kind in ("ppo", "bc") and path:
        from training.common import LearnedPolicy

        return LearnedPolicy(env, path)
    if name not in makers:
        raise ValueError(f"unknown policy {name!r}; valid policies: {sorted(makers)}, ppo:PATH, bc:PATH")
    return makers[name]()


POLICIES = ("expert", "expert-lidar", "pure-pursuit", "proportional", "zero", "random")

__all__ = ["POLICIES", "make_policy"]
