"""The leader's tape: a one-copy engine on a fixed layout records its leader once and replays it.

The leader is scripted: its command at each step is a function of the layout and of its own states so far,
never of the followers (they reach it only through a contact, which holds it). On a fixed layout
(``paper`` and the courses) every episode's leader therefore drives the same steps until a contact holds it.
The tape records, step by step, what the live :class:`fleet_env.leader.Leaders` and the targets computed
(the leader's command and applied state, its formation and progress, the targets and their preview), and a
later episode whose leader state matches the tape exactly reads those rows instead of computing them.

* Exact by construction: a row is replayed only if the leader's applied (pose, v, gamma) equals the recorded
  one bit for bit; the first step where it does not (a contact held the leader), the live leader is rebuilt
  (:meth:`fleet_env.engine.Engine.sync_leader`: a copy of the live leader saved every ``EVERY`` recorded
  steps, then the recorded steps after it again) and runs live to the episode's end. The rebuild checks each
  recomputed command against the tape.
* Only steps of episodes that matched the tape from their start and whose leader has not been in a contact
  are recorded; the tape grows as episodes get further along the route, up to the step where the leader
  is done (at its route's end): an episode that goes on after that (``max_steps`` beyond the route) runs
  its leader live from there, so a long episode's memory stays flat.
* What only the live objects hold (the SFR, the events, the trajectory record, the avoidance memory) is
  rebuilt on demand: the :class:`fleet_env.leader.Leader` view of the copy asks for it before it reads them.

Memory: on ``paper`` (1,400 steps) about 5 MB, most of it the saved copies of the live leader; a pickled
engine carries its tape (so a copy made at any point, of any part of the env, stays consistent). Objects
read from ``env.leader`` (its trajectory record, events, plan) are the live leader's at the time they are
read: read them again after a step rather than keeping them.

A batched engine (K > 1) has no tape: its leaders cost one batched call per step for all copies.
"""

from __future__ import annotations

import copy

import numpy as np

# what a step writes into the Leaders' row (arrays of copy 0) and into the engine's targets
LEADER_FIELDS = ("F", "rate", "accel", "goal", "waypoint", "progress", "segment", "done", "step_count", "reconfiguring")
TARGET_FIELDS = ("target_pose", "target_v", "target_omega", "preview")
EVERY = 4  # steps between two saved copies of the live leader (a rebuild recomputes at most EVERY - 1 steps)


def _shared(leaders) -> dict:
    """A deepcopy memo that keeps the episode's scenarios shared, not copied (fixed for the episode; the
    restored leader's ``sc`` is the env's ``scenario``)."""
    return {id(p.sc): p.sc for p in leaders.plans if p is not None}


class LeaderTape:
    """Rows 0 .. n of a fixed layout's leader: ``state[j]`` = (x, y, theta, v, gamma) after step j (row 0:
    at reset), ``command[j]`` = the leader's (v, gamma) command at step j (j >= 1), ``row(j)``: the leader's
    and targets' values after step j."""

    def __init__(self, capacity: int = 256):
        self.n = -1  # the last step recorded (-1: not even the reset)
        self.state = np.zeros((capacity, 5))
        self.command = np.zeros((capacity, 2))
        self._last: list = []  # the last recorded step's values, (owner, field, value) for every field
        self._rows: list[list] = []  # the same, only those that changed since the step before
        self._saved: list = []  # deep copies of the live Leaders after steps 0, EVERY, 2 EVERY, ...
        self.complete = False  # the last row's leader is done (at its route's end): nothing more is recorded

    def record(self, j: int, state: np.ndarray, command, leaders, engine) -> None:
        """Step ``j``'s row (j = n + 1), read from copy 0 of the live ``leaders`` and ``engine``."""
        if j != self.n + 1:
            raise RuntimeError(f"the tape records step {self.n + 1} next, not {j}")
        if j >= len(self.state):
            self.state = np.concatenate([self.state, np.zeros_like(self.state)])
            self.command = np.concatenate([self.command, np.zeros_like(self.command)])
        self.state[j] = state
        if command is not None:
            self.command[j] = command
        row = [("leaders", f, np.copy(getattr(leaders, f)[0])) for f in LEADER_FIELDS]
        row += [("engine", f, np.copy(getattr(engine, f)[0])) for f in TARGET_FIELDS]
        # what changed since the step before (a step is played after the one before it, or after the reset,
        # whose values are row 0's: a fixed layout's reset is the same every episode)
        self._rows.append(row if j == 0 else [r for r, before in zip(row, self._last) if not np.array_equal(r[2], before[2])])
        self._last = row
        if j % EVERY == 0:
            self._saved.append(copy.deepcopy(leaders, _shared(leaders)))
        self.n = j
        self.complete = bool(leaders.done[0])

    def restore(self, leaders, through: int) -> int:
        """Make ``leaders`` (in place, its trajectory record too) the saved live leader of the latest saved
        step <= ``through``; that step."""
        i = min(through // EVERY, len(self._saved) - 1)
        saved = copy.deepcopy(self._saved[i], _shared(leaders))
        store = leaders.store
        store.__dict__.update(saved.store.__dict__)
        leaders.__dict__.update(saved.__dict__)
        leaders.store = store
        return i * EVERY

    def matches(self, j: int, pose: np.ndarray, v: float, gamma: float) -> bool:
        """Step ``j`` is recorded and its state is ``pose`` (3,), ``v``, ``gamma`` exactly."""
        if j > self.n:
            return False
        row = self.state[j]
        return bool(row[3] == v and row[4] == gamma and row[0] == pose[0] and row[1] == pose[1] and row[2] == pose[2])

    def play(self, j: int, leaders, engine) -> None:
        """Write step ``j``'s row into copy 0 of ``leaders`` and ``engine``, which hold step j - 1's (only
        what changed is written)."""
        for owner, f, value in self._rows[j]:
            getattr(leaders if owner == "leaders" else engine, f)[0] = value
