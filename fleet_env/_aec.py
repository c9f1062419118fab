"""The AEC view of the ParallelEnv, with every action checked when it is given.

PettingZoo's ``parallel_to_aec`` buffers each agent's action until the last agent of the cycle has acted,
then steps the parallel env; a bad action found then stays in the buffer and every later step fails
until ``reset()``. Here each action is checked on arrival, before anything is buffered, following
PettingZoo's AEC convention: a live agent steps with an action (:func:`fleet_env.actions.check_action`),
a terminated or truncated one with ``None`` (which removes it). Anything else raises ``ValueError`` and
leaves the env as it was, so the same agent can then be stepped correctly.
"""

from __future__ import annotations

from pettingzoo.utils import parallel_to_aec
from pettingzoo.utils.wrappers import BaseWrapper

from fleet_env.actions import check_action


class CheckedAEC(BaseWrapper):
    def step(self, action) -> None:
        agent = self.agent_selection
        if agent is not None and agent in self.terminations:
            if self.terminations[agent] or self.truncations[agent]:
                if action is not None:
                    raise ValueError(f"{agent} is done (terminated or truncated): step it with None, as PettingZoo's AEC API "
                                     f"asks, got {action!r}")
            elif action is None:
                raise ValueError(f"{agent} is live: step it with an action of its action space (None is for a done agent)")
            else:
                check_action(action, agent)
        super().step(action)


def checked_aec(par_env) -> CheckedAEC:
    return CheckedAEC(parallel_to_aec(par_env))
