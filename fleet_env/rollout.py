"""The command layer's one episode loop and its policy lookup (used by ``demo``, ``benchmark``, ``reproduce``).

``make_policy(name, env)``: a policy by registered name (:mod:`baselines.registry`, with the trained
families of :mod:`training` registered); ``policy_names()``: the names the CLI help lists.
``run_episode(env, policy, seed, on_step=None)``: reset env and policy with ``seed``, step until the episode
ends, record the metrics (:class:`fleet_env.metrics.EpisodeRecorder`, returned); ``on_step(actions, out)``
sees every step's actions and ``env.step``'s result.
"""

from __future__ import annotations

from typing import Callable


def _registry():
    import baselines
    import training  # noqa: F401  (registers bc:PATH and ppo:PATH; imports no torch)

    return baselines


def make_policy(name: str, env):
    return _registry().make_policy(name, env)


def policy_names() -> list[str]:
    return _registry().names()


def run_episode(env, policy, seed: int | None = None, on_step: Callable | None = None):
    """One episode of ``policy`` on the (parallel) ``env``; returns its :class:`EpisodeRecorder`."""
    from fleet_env.metrics import EpisodeRecorder

    obs, infos = env.reset(seed=seed)
    policy.reset(seed=seed)
    rec = EpisodeRecorder(env)
    rec.reset(infos)
    while env.agents:
        actions = policy.act(obs, infos)
        out = env.step(actions)
        obs, rewards, _, _, infos = out
        rec.record(infos, rewards)
        if on_step is not None:
            on_step(actions, out)
    return rec
