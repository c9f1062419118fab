"""The AEC view of the ParallelEnv, with every action checked when it is given.

PettingZoo's ``parallel_to_aec`` buffers each agent's action until the last agent of the cycle has acted,
then steps the parallel env; a bad action found then stays in the buffer and every later step fails
until ``reset()``. Checking each action on arrival (:func:`fleet_env.actions.check_action`) rejects it
before anything is buffered.
"""

from __future__ import annotations

from pettingzoo.utils import parallel_to_aec
from pettingzoo.utils.wrappers import BaseWrapper

from fleet_env.actions import check_action


class CheckedAEC(BaseWrapper):
    def step(self, action) -> None:
        agent = self.agent_selection
        if action is not None and agent is not None and not (self.terminations.get(agent) or self.truncations.get(agent)):
            check_action(action, agent)
        super().step(action)


def checked_aec(par_env) -> CheckedAEC:
    return CheckedAEC(parallel_to_aec(par_env))
