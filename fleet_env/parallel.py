"""FleetParallelEnv: N learned or scripted followers keep a deformable formation behind a scripted leader.

## Description

A leader (part of the environment) drives a waypoint route, avoids obstacles with elliptic limit cycles and
reconfigures the formation with the SFR of Vilca, Adouane & Mezouar (IEEE T-ITS 2018) when an obstacle or a
corridor is too narrow for it. Each follower ``follower_i`` steers a car-like vehicle (eq. (1), exact arcs,
T_s = 0.1 s) and should track its virtual target (eq. (2)-(4)) without touching anything.

## Action space

``Box(-1, 1, (2,), float32)`` per agent, mapped by :mod:`fleet_env.actions` (finite values outside [-1, 1]
are clipped; strings, bools, complex or non-finite values raise ValueError naming the agent). By default
(``action.mode="rate"``) an action is the change of the command within what the actuators allow in one step
(``VehicleParams.actuator``, default 3 m/s^2 and 1 rad/s: 0.3 m/s and 0.1 rad per step), from the command
the vehicle applied last step (the observation's ``speed`` and ``steering``):

| index | meaning | maps to |
|---|---|---|
| 0 | speed change | v = clip(v_prev + 0.3 a0, 0, v_max) (forward only) |
| 1 | steering change | gamma = clip(gamma_prev + 0.1 a1, -gamma_max, gamma_max) |

so every action in the box is reachable and a = 0 holds the command. ``action.mode="absolute"`` (env v0-v3)
maps a0 -> v = (a0 + 1) / 2 * v_max and a1 -> gamma = a1 * gamma_max, then the actuator limits cut the change
to the same window. ``env.action_map`` is the mapping (its ``actions(v, gamma, v_prev, gamma_prev)`` is the
inverse, for controllers); ``infos[agent]["command"]`` is what was applied.

## Observation space

float32 Box with finite bounds; ``env.observation_layout`` maps each name to its slice (defaults: 16 lidar
beams, 6 neighbours, 4 preview times; the table, the layout and the space all come from
:data:`fleet_env.terms.OBSERVATION`). Vehicle-frame quantities are in the follower's frame (x forward, y
left), positions of vehicles are footprint centres.

{observation_table}

Missing neighbours (fewer than k other vehicles) read (max_vehicle_distance, 0, 0, 0).

## Rewards

Per follower, the sum of the terms of :data:`fleet_env.terms.REWARD`, each weighted by the
``RewardConfig`` weight of the same name (:func:`fleet_env.terms.reward_weights`) and reported in
``infos[agent]["reward_<term>"]``. Every step without a contact earns >= 0, so no policy gains by ending an
episode early. With d the distance to the target and the proximity p = 1 - min(d, tracking_clip) /
tracking_clip, tracking is a wide linear term (a gradient out to 10 m) plus a sharp one (6.7 per metre at
d = 0: a step at 0.03 m earns ~0.7 more than one at 0.3 m); heading and smoothness live inside p
(:class:`fleet_env.config.RewardConfig` has the derivation):

| term | value | range (defaults) |
|---|---|---|
| tracking | w_tracking * p | [0, 1] |
| precision | w_precision * exp(-d / precision_scale) | (0, 1] |
| heading | w_heading * p * (1 + cos e_theta) / 2 | [0, 0.2] |
| smoothness | w_smoothness * p * (1 - ((dv / 0.3 m/s)^2 + (dgamma / 0.1 rad)^2) / 2) (the change of the applied command against the actuator window) | [0, 0.1] |
| collision | -collision_penalty on a step with any contact of this follower | {-10, 0} |

Defaults: w_tracking 1, tracking_clip 10 m, w_precision 1, precision_scale 0.15 m, w_heading 0.2,
w_smoothness 0.1, collision_penalty 10.

## Episode end

* a contact (``termination.end_on_collision``, default True) ends the episode for the whole fleet on that
  step: the followers in the contact are **terminated**; every other follower is **truncated** (its episode
  was cut short by something outside its control, so learners should bootstrap). A leader contact
  truncates every follower (the leader is part of the environment). With ``end_on_collision=False`` the
  colliders are held at their last free pose and the episode goes on;
* truncated (all agents): after ``max_steps`` steps (default: the scenario's horizon).

## State

``env.state()`` (``env.state_space``, ``env.state_layout``): the global state for centralised critics,
6 + 14 N values in the leader's frame (every vehicle's pose and command, every target's pose and
velocity, the formation, whether it is changing, the route progress); :mod:`fleet_env.state` lists the
terms and bounds.

## Conditions

``conditions`` (:class:`fleet_env.conditions.ConditionsConfig`, all off by default): the target entries of
the observation (e_x .. target_path) come from the last broadcast the follower received (``latency_steps`` old, lost
with probability ``packet_loss``, optionally noisy) and are expressed from its own, optionally noisy, pose.
Rewards, infos and metrics always use the true targets and poses.

## Infos

``infos[agent]`` is one level of numbers and fixed-shape arrays (what TorchRL and other clients can spec):

| key | meaning |
|---|---|
| target_pose (3,), target_velocity (2,) | the virtual target (x_T, y_T, theta_T) and (v_T, omega_T) |
| tracking_error | distance to the target [m] |
| nearest_vehicle_distance | to the nearest other vehicle [m, centre to centre] |
| collision | bool: a contact of this follower this step |
| command (2,) | (v, gamma) applied |
| reward_tracking, reward_precision, reward_heading, reward_smoothness, reward_collision | the weighted reward terms |
| broadcast_age | steps since the target broadcast this follower holds was sent (0 on the ideal link) |
| obstacle_ellipses (M, 5) | privileged: the obstacles' enclosing ellipses (cx, cy, A, B, Omega) in the follower's frame (true shapes: a policy that uses them is not sensor-only); M is the most obstacles the scenario can hold, rows past ``n_obstacles`` are zeros |
| n_obstacles | how many of those rows are obstacles |
| step, formation (N, 2), reconfiguring, route_progress [0, 1], leader_done, leader_pose (3,) | the fleet's (the same in every agent's info) |

## Arguments

``fleet_env.parallel_env(scenario="paper", render_mode=None, **overrides)``: ``overrides`` are
:class:`fleet_env.config.EnvConfig` fields (``scenario_options``, ``max_steps`` (alias ``max_cycles``, as
PettingZoo names it), ``action``, ``reward``, ``observation``, ``termination``, ``control``, ``conditions``,
``render``) merged recursively; an unknown keyword raises TypeError, an unknown key inside a section
ValueError, each listing the valid ones.

## Version history

* v4 (issue 23): actions are the change of the command within the actuator window by default
  (``action.mode="rate"``; "absolute" keeps v3's mapping); the reward gains the sharp ``precision`` term,
  ``tracking_clip`` goes from 5 m to 10 m and smoothness is measured against the actuator window. The
  dynamics and observations are v3's (the expert drives as before, to float32 rounding), but actions and
  rewards change meaning, so v3 models do not carry over.
* v3 (issue 21): the observation gains ``broadcast_age`` (its last value: how long ago the broadcast the
  target terms come from was sent, so a follower can predict its target over a late or lost packet; the
  expert does, :mod:`fleet_env.control.estimator`); the leader's limits of eq. (29)-(30) are computed for
  r_c_min times the scenario's ``steering_margin`` (1.15) and the SFR's clock runs per metre the leader
  drives, keeping every target's curvature within 1 / (1.15 r_c_min) on every layout
  (:mod:`fleet_env.formation.clock`). Observations and the leader's dynamics change, so v2 models do not
  carry over; rewards unchanged.
* v2 (issue 13): infos one level of numbers and fixed-shape arrays (``reward_<term>`` for
  ``reward_terms``, the ``fleet`` and ``privileged`` entries at the top level, obstacle rows padded to a
  fixed count); a global ``state()``; observations, rewards and dynamics unchanged.
* v2 (issue 12): the same env on the batched engine (:mod:`fleet_env.engine`; :func:`fleet_env.vector_env`
  steps many copies at once); observations, rewards and infos unchanged (checked against outputs recorded
  before it), so v2 models carry over. On a fixed layout the env replays its scripted leader from a tape
  recorded on its first episodes (:mod:`fleet_env.tape`; the same numbers bit for bit).
* v2: the observation gains ``target_path`` (the target's previewed positions, indices 6-13 by default;
  everything after it moves by 8); actuator limits on every vehicle by default (3 m/s^2, 1 rad/s); the
  leader and the targets reworked (issue 11): the SFR on a smooth time scale, targets that never move
  backwards, target headings with the lateral rate, layouts certified on turns. Dynamics and observations
  change, so v1 models do not carry over.
* v1: rewards >= 0 on every step without a contact (bounded tracking term with heading and smoothness
  shaped inside it; returns change meaning); a collision terminates only the followers in the contact and
  truncates the others.
* v0: initial release.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from fleet_env import actions as act
from fleet_env import config as cfgmod
from fleet_env import terms
from fleet_env._version import ENV_NAME
from fleet_env.engine import Engine
from fleet_env.vector import agent_infos

__doc__ = __doc__.replace("{observation_table}", terms.observation_table(cfgmod.ObservationConfig()))


class FleetParallelEnv(ParallelEnv):
    __doc__ = __doc__

    metadata = {"name": ENV_NAME, "render_modes": ["human", "rgb_array"], "render_fps": 10, "is_parallelizable": True}

    def __init__(self, scenario="paper", render_mode: str | None = None, **overrides):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.config = cfgmod.env_config(scenario, overrides, "parallel_env")
        self.engine = Engine(self.config, 1)
        self.spec_ = self.engine.spec
        self.seeded_layout = self.engine.seeded_layout
        self.render_mode = render_mode
        self.n_followers = self.engine.n_followers
        self.possible_agents = [f"follower_{i}" for i in range(self.n_followers)]
        self.agents: list[str] = []
        self.observation_layout = self.engine.layout
        low, high = self.engine.obs_low, self.engine.obs_high
        # each agent its own space objects (seeding one does not re-seed the others)
        self._obs_spaces = {a: spaces.Box(low, high, dtype=np.float32) for a in self.possible_agents}
        self._act_spaces = {a: spaces.Box(-1.0, 1.0, (2,), dtype=np.float32) for a in self.possible_agents}
        # the global state for centralised critics (fleet_env.state: every vehicle, target and the phase)
        self.state_space = spaces.Box(self.engine.state_low, self.engine.state_high, dtype=np.float32)
        self.state_layout = self.engine.state_layout
        self._renderer = None
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / self.engine.dt)))

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self._act_spaces[agent]

    def state(self) -> np.ndarray:
        """The global state (``state_space``; its terms and bounds: :mod:`fleet_env.state`)."""
        self._copy()
        return self.engine.state(None)[0]

    def _check_agent(self, agent) -> None:
        if agent not in self.possible_agents:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")

    # ------------------------------------------------------------------ the copy's state, read-only
    @property
    def np_random(self) -> np.random.Generator:
        if self.engine.rngs[0] is None:
            from gymnasium.utils import seeding

            self.engine.rngs[0], _ = seeding.np_random()
        return self.engine.rngs[0]

    @property
    def _np_random(self):
        return self.engine.rngs[0]

    def _copy(self):
        if self.engine.copies[0] is None:
            raise RuntimeError("the env has not been reset yet; call reset() first")
        return self.engine.copies[0]

    @property
    def scenario(self):
        """The layout being played (a fixed layout's before the first reset, else None until then)."""
        cp = self.engine.copies[0]
        return cp.scenario if cp is not None else self.engine.fixed

    world = property(lambda self: self._copy().world, doc="The pymunk world (:class:`fleet_env.world.World`).")
    leader = property(lambda self: self._copy().leader, doc="The scripted leader (:class:`fleet_env.leader.Leader`).")
    channel = property(lambda self: self._copy().channel, doc="The conditions' link (:class:`fleet_env.conditions.Channel`).")
    max_steps = property(lambda self: int(self._copy().max_steps), doc="This episode's horizon [steps].")
    step_count = property(lambda self: int(self.engine.step_count[0]), doc="Steps since reset.")
    target_pose = property(lambda self: self.engine.target_pose[0], doc="The followers' virtual targets (N, 3) now.")
    params = property(lambda self: self.engine.params, doc="The vehicle model (the scenario's after reset).")
    dt = property(lambda self: self.engine.dt, doc="The step [s].")
    action_map = property(lambda self: self.engine.action_map, doc="The mapping of actions to commands (:mod:`fleet_env.actions`).")
    lidar = property(lambda self: self.engine.lidar, doc="The followers' lidar model.")

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int | None = None, options: dict | None = None):
        # ``options`` is accepted for API compatibility and unused: layouts come from the scenario config
        self.engine.reset_copy(0, seed)
        self.agents = list(self.possible_agents)
        out = self.engine.output(None, first=True)
        return self._per_agent(out.obs), self._agent_infos(out.infos)

    def step(self, actions):
        if not self.agents:
            raise RuntimeError("step() called on an ended episode (or before reset()); call reset() first")
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
        if actions.keys() != set(self.agents):
            unknown = [a for a in actions if a not in self.agents]
            if unknown:
                raise ValueError(f"actions for unknown or inactive agent(s) {unknown}; active agents are {self.agents}")
            raise ValueError(f"missing actions for agent(s) {[a for a in self.agents if a not in actions]}")
        batch = np.array([[act.check_action(actions[a], a) for a in self.agents]])
        out = self.engine.step(batch)
        obs, infos = self._per_agent(out.obs), self._agent_infos(out.infos)
        rewards = dict(zip(self.agents, out.reward[0].tolist()))
        terminations = dict(zip(self.agents, out.terminated[0].tolist()))
        truncations = dict(zip(self.agents, out.truncated[0].tolist()))
        if out.done[0]:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def _per_agent(self, batch: np.ndarray) -> dict:
        return {a: batch[0, i] for i, a in enumerate(self.possible_agents)}

    def _agent_infos(self, b: dict) -> dict:
        """Per-agent infos (the env docstring's table) from the engine's arrays of copy 0."""
        return agent_infos(b, 0, self.possible_agents)

    # ------------------------------------------------------------------ rendering
    def render(self, mode: str | None = None):
        """The current frame (``rgb_array``: (H, W, 3) uint8) or a window update (``human``); None without a
        render mode. ``mode`` is accepted for clients that pass the env's own ``render_mode`` (RLlib's
        ``ParallelPettingZooEnv``); another mode than the env's is an error."""
        if mode is not None and mode != self.render_mode:
            raise ValueError(f"render(mode={mode!r}): this env renders in its own render_mode {self.render_mode!r}, set at construction")
        if self.render_mode is None:
            gymnasium.logger.warn("render() called on an env made without a render_mode: nothing to draw (make it with "
                                  "render_mode='rgb_array' or 'human')")
            return None
        if self.engine.copies[0] is None:
            raise RuntimeError("render() called before reset(): there is no state to draw yet; call reset() first")
        if self._renderer is None:
            from fleet_env.render import Renderer

            rc = self.config.render
            self._renderer = Renderer(self.render_mode, self.metadata["render_fps"], rc.width, rc.height, rc.pixels_per_meter, rc.lidar)
        return self._renderer.draw(self)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None  # pygame surfaces do not pickle; a new one opens on the next render()
        return state
