"""Training of learned followers (stable-baselines3); needs the ``train`` extra.

Importing it registers the trained-follower families ``bc:PATH``, ``ppo:PATH`` and ``rllib:PATH`` in the policy registry
(:mod:`baselines.registry`); they load lazily, so the import itself needs no torch.
"""

from baselines.registry import register_prefix


def _learned(env, path):
    from training.common import LearnedPolicy

    return LearnedPolicy(env, path)


def _rllib(env, path):
    from training.rllib import RLlibPolicy

    return RLlibPolicy(env, path)


register_prefix("bc", _learned, "a behaviour-cloned follower: the run folder of `fleet-env train bc`")
register_prefix("ppo", _learned, "a PPO follower: the run folder of `fleet-env train ppo`")
register_prefix("rllib", _rllib, "an RLlib PPO follower: the run folder of `fleet-env train rllib` (the rllib extra; RLlib checkpoints are pickles: load only from a trusted source)")
