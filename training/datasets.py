"""Expert demonstrations as Minari datasets (the ``minari`` extra): ``fleet-env record`` writes them and
``fleet-env train bc --dataset ID`` reads them.

A dataset holds episodes of ``fleet_env/Follower-v4`` on one scenario: ``follower_0`` is driven by the
expert's own action for each observation (``info["expert_action"]``, oracle perception), the other
followers by the expert too, so every (observation, action) pair is an expert label. Each episode's infos
are stored too (Follower-v4's: the expert's action, the tracking error, the collision flag, the target,
the reward terms, ...), one row per observation. Minari keeps datasets
under ``MINARI_DATASETS_PATH`` (default ``~/.minari/datasets``).
"""

from __future__ import annotations

import re

import numpy as np

from fleet_env._validate import UsageError


_DATASET_ID = re.compile(r"(?:[\w.-]+/)*[\w.-]+-v\d+")  # Minari's form: namespace/name-vN


def _minari():
    try:
        import minari
    except ImportError:
        raise UsageError("Minari datasets need the minari extra: pip install 'fleet-env[minari]'") from None
    return minari


def record_minari(dataset_id: str, scenario: str = "paper", episodes: int = 10, seed: int = 0, max_steps: int | None = None,
                  scenario_options: dict | None = None):
    """Record ``episodes`` expert episodes (reset seeds ``seed``, ``seed + 1``, ...) as the Minari dataset
    ``dataset_id``; returns it."""
    import gymnasium as gym

    import fleet_env  # noqa: F401  (registers Follower-v4)

    if not (isinstance(dataset_id, str) and _DATASET_ID.fullmatch(dataset_id)):  # (Minari's own check comes after the episodes, with a traceback)
        raise UsageError(f"a dataset id is namespace/name-vN (e.g. fleet/paper-expert-v0), got {dataset_id!r}")
    minari = _minari()
    from minari.data_collector import EpisodeBuffer

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise UsageError(f"episodes must be a positive integer, got {episodes!r}")
    kwargs = {"scenario_options": dict(scenario_options or {})}
    if max_steps:
        kwargs["max_steps"] = max_steps
    try:
        env = gym.make("fleet_env/Follower-v4", scenario=scenario, **kwargs)
    except (TypeError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    buffers = []
    for k in range(episodes):
        obs, info = env.reset(seed=seed + k)
        O, A, R, T, TR, I = [obs], [], [], [], [], [info]
        while True:
            action = info["expert_action"]
            obs, reward, term, trunc, info = env.step(action)
            I.append(info)
            O.append(obs)
            A.append(action)
            R.append(float(reward))
            T.append(bool(term))
            TR.append(bool(trunc))
            if term or trunc:
                break
        buffers.append(EpisodeBuffer(id=k, seed=seed + k, observations=np.asarray(O, dtype=np.float32), actions=np.asarray(A, dtype=np.float32),
                                     rewards=R, terminations=T, truncations=TR, infos=_stacked(I)))
    try:
        return minari.create_dataset_from_buffers(dataset_id, buffers, env=env, eval_env=env.spec, algorithm_name="fleet_env expert (oracle)",
                                                  author="fleet_env", description=f"expert demonstrations on {scenario}, Follower-v4")
    except ValueError as exc:  # a bad or existing id
        raise UsageError(str(exc)) from None


def _stacked(infos: list[dict]) -> dict:
    """An episode's infos (one per observation, the same keys each: Follower-v4's) as {key: array}, the
    first axis the step, as Minari stores them."""
    return {k: np.asarray([info[k] for info in infos]) for k in infos[0]}


def load_minari(dataset_id: str) -> dict:
    """A Minari dataset's samples as BC reads them: ``obs`` (M, D) and ``actions`` (M, 2) float32 (every
    observation but each episode's last, with the action taken from it), ``episode`` (M,)."""
    minari = _minari()
    try:
        ds = minari.load_dataset(dataset_id)
    except (FileNotFoundError, ValueError) as exc:
        raise UsageError(f"no Minari dataset {dataset_id!r}: {exc}") from None
    obs, actions, episode = [], [], []
    for ep in ds.iterate_episodes():
        obs.append(np.asarray(ep.observations[:-1], dtype=np.float32))
        actions.append(np.asarray(ep.actions, dtype=np.float32))
        episode.append(np.full(len(ep.actions), ep.id))
    m = sum(len(a) for a in actions)
    return {"obs": np.concatenate(obs), "actions": np.concatenate(actions), "episode": np.concatenate(episode),
            "agent": np.zeros(m, dtype=int), "part": np.zeros(m, dtype=int), "round": np.zeros(m, dtype=int)}
