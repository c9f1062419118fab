"""TorchRL on the batch engine: :class:`FleetTorchRLEnv`, an ``EnvBase`` over :func:`fleet_env.vector_env` with
``batch_size=(K,)`` and one group of agents, ``follower`` (as TorchRL's ``VmasEnv`` does for VMAS). Needs the
``torchrl`` extra.

Keys, K copies of N followers (``td[...]`` of a step)::

    ("follower", "observation")   (K, N, D) float32, bounded by the env's observation bounds
    ("follower", "action")        (K, N, 2) float32 in [-1, 1]
    ("follower", "reward")        (K, N, 1)
    ("follower", "done" | "terminated" | "truncated")   (K, N, 1) bool
    ("follower", "info", NAME)    (K, N) per-follower infos: tracking_error, nearest_vehicle_distance, collision
    "state"                       (K, S) the global state (:mod:`fleet_env.state`), for centralised critics
    "done" | "terminated" | "truncated"   (K, 1) bool: the copy's episode ended (every follower ends with it)

Resets follow TorchRL's partial-reset convention: ``reset(td)`` with ``td["_reset"]`` (K, 1) resets those
copies only (``vector_env(..., autoreset=False).reset_copies``), each from its own generator; a full reset
draws from the seed of :meth:`set_seed` (copy k from seed + k, so copy k plays what ``parallel_env``
plays after ``reset(seed=seed + k)``), else goes on with the copies' generators.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

GROUP = "follower"
INFO_KEYS = ("tracking_error", "nearest_vehicle_distance", "collision")


class FleetTorchRLEnv(EnvBase):
    """``FleetTorchRLEnv(num_envs, scenario="paper", **overrides)``: ``overrides`` go to :func:`fleet_env.vector_env`."""

    def __init__(self, num_envs: int = 1, scenario="paper", device="cpu", **overrides):
        from fleet_env.vector import FleetVectorEnv

        self.venv = FleetVectorEnv(num_envs, scenario, autoreset=False, **overrides)
        super().__init__(batch_size=torch.Size([self.venv.num_envs]), device=device)
        self._seed = None
        self._make_specs()

    @property
    def n_agents(self) -> int:
        return self.venv.n_followers

    def _make_specs(self) -> None:
        K, N = self.venv.num_envs, self.venv.n_followers
        single = self.venv.single_observation_space
        low = torch.as_tensor(np.broadcast_to(single.low, (K, N) + single.shape).copy())
        high = torch.as_tensor(np.broadcast_to(single.high, (K, N) + single.shape).copy())
        state = self.venv.single_state_space
        flag = lambda shape: Categorical(2, shape=shape, dtype=torch.bool, device=self.device)  # noqa: E731
        info = Composite({"tracking_error": Unbounded((K, N), dtype=torch.float32), "nearest_vehicle_distance": Unbounded((K, N), dtype=torch.float32),
                          "collision": flag((K, N))}, shape=(K, N))
        self.observation_spec = Composite({
            GROUP: Composite({"observation": Bounded(low, high, (K, N) + single.shape, dtype=torch.float32), "info": info}, shape=(K, N)),
            "state": Bounded(torch.as_tensor(np.broadcast_to(state.low, (K,) + state.shape).copy()),
                             torch.as_tensor(np.broadcast_to(state.high, (K,) + state.shape).copy()), (K,) + state.shape, dtype=torch.float32),
        }, shape=(K,), device=self.device)
        self.action_spec = Composite({GROUP: Composite({"action": Bounded(-1.0, 1.0, (K, N, 2), dtype=torch.float32)}, shape=(K, N))},
                                     shape=(K,), device=self.device)
        self.reward_spec = Composite({GROUP: Composite({"reward": Unbounded((K, N, 1), dtype=torch.float32)}, shape=(K, N))},
                                     shape=(K,), device=self.device)
        self.done_spec = Composite({
            "done": flag((K, 1)), "terminated": flag((K, 1)), "truncated": flag((K, 1)),
            GROUP: Composite({"done": flag((K, N, 1)), "terminated": flag((K, N, 1)), "truncated": flag((K, N, 1))}, shape=(K, N)),
        }, shape=(K,), device=self.device)

    def _set_seed(self, seed: int | None):
        self._seed = seed
        return seed

    def _reset(self, tensordict: TensorDict | None = None, **kwargs) -> TensorDict:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        K = self.venv.num_envs
        if mask is None or bool(mask.all()):
            seed, self._seed = self._seed, None  # a seed set by set_seed serves the next full reset
            obs, infos = self.venv.reset(seed=seed)
        else:
            ids = torch.nonzero(mask.reshape(K)).flatten().tolist()
            obs, infos = self.venv.reset_copies(ids)
        ended = np.zeros((K, self.venv.n_followers), dtype=bool)
        return self._out(obs, infos, None, ended, ended)

    def _step(self, tensordict: TensorDict) -> TensorDict:
        actions = tensordict.get((GROUP, "action")).detach().cpu().numpy()
        obs, rewards, terminated, truncated, infos = self.venv.step(actions)
        return self._out(obs, infos, rewards, terminated, truncated)

    def _out(self, obs, infos, rewards, terminated, truncated) -> TensorDict:
        K, N = terminated.shape
        f = lambda a, dtype=torch.float32: torch.as_tensor(np.asarray(a), dtype=dtype, device=self.device)  # noqa: E731
        done = terminated | truncated
        group = {"observation": f(obs), "terminated": f(terminated[..., None], torch.bool), "truncated": f(truncated[..., None], torch.bool),
                 "done": f(done[..., None], torch.bool),
                 "info": TensorDict({k: f(infos[k], torch.bool if k == "collision" else torch.float32) for k in INFO_KEYS}, batch_size=(K, N))}
        if rewards is not None:
            group["reward"] = f(rewards[..., None])
        copy_done = done.any(axis=1, keepdims=True)
        return TensorDict({GROUP: TensorDict(group, batch_size=(K, N)), "state": f(self.venv.state()),
                           "done": f(copy_done, torch.bool), "terminated": f(terminated.any(axis=1, keepdims=True), torch.bool),
                           "truncated": f(copy_done & ~terminated.any(axis=1, keepdims=True), torch.bool)}, batch_size=(K,), device=self.device)
