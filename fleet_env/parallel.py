"""FleetParallelEnv: N learned or scripted followers keep a deformable formation behind a scripted leader.

## Description

A leader (part of the environment) drives a waypoint route, avoids obstacles with elliptic limit cycles and
reconfigures the formation with the SFR of Vilca, Adouane & Mezouar (IEEE T-ITS 2018) when an obstacle or a
corridor is too narrow for it. Each follower ``follower_i`` steers a car-like vehicle (eq. (1), exact arcs,
T_s = 0.1 s) and should track its virtual target (eq. (2)-(4)) without touching anything.

## Action space

``Box(-1, 1, (2,), float32)`` per agent, mapped linearly (finite values outside [-1, 1] are clipped):

| index | meaning | maps to |
|---|---|---|
| 0 | speed | v = (a0 + 1) / 2 * v_max, in [0, v_max] (forward only) |
| 1 | steering | gamma = a1 * gamma_max |

The world then applies every vehicle's actuator limits (``VehicleParams.actuator``, default 3 m/s^2 and
1 rad/s: at most 0.3 m/s and 0.1 rad of change per step from what it applied last step), whatever drives
it; ``infos[agent]["command"]`` is what was applied.

## Observation space

float32 Box with finite bounds; ``env.observation_layout`` maps each name to its slice. Vehicle-frame
quantities are in the follower's frame (x forward, y left), positions of vehicles are footprint centres.

| index | name | meaning | bounds |
|---|---|---|---|
| 0 | e_x | target position ahead [m] | +/- max_error |
| 1 | e_y | target position left [m] | +/- max_error |
| 2 | sin_e_theta | sin(theta_T - theta) | +/- 1 |
| 3 | cos_e_theta | cos(theta_T - theta) | +/- 1 |
| 4 | target_speed | v_T [m/s] (eq. (3)) | +/- 2 v_max |
| 5 | target_yaw_rate | omega_T [rad/s] (eq. (4)) | +/- 2 v_max / r_c_min |
| 6 .. 6+2K-1 | target_path | the target's position (x, y) [m] at each of the K ``preview_times`` ahead (default 1.5, 3, 4.5, 6 s; ``Leader.preview``) | +/- (max_error + 2 v_max t_K) |
| next | speed | own v applied last step [m/s] | [0, v_max] |
| next | steering | own gamma applied last step [rad] | +/- gamma_max |
| next B | lidar | ranges of B beams from -pi (behind) counter-clockwise [m] | [0, max_range] |
| next 4k | neighbours | k nearest other vehicles (leader included), nearest first: (dx, dy, dvx, dvy) | +/- max_vehicle_distance, +/- 2 v_max |
| last | reconfiguring | 1 while the SFR changes the formation, else 0 | [0, 1] |

Missing neighbours (fewer than k other vehicles) read (max_vehicle_distance, 0, 0, 0).

## Rewards

Per follower, each term in ``infos[agent]["reward_terms"]`` (weights in ``RewardConfig``). Every step
without a contact earns >= 0, so no policy gains by ending an episode early; the shaping terms live inside
the proximity p = 1 - min(d, tracking_clip) / tracking_clip (d: distance to the target), so a follower far
from its target earns nothing from them:

| term | value | range (defaults) |
|---|---|---|
| tracking | w_tracking * p | [0, 1] |
| heading | w_heading * p * (1 + cos e_theta) / 2 | [0, 0.2] |
| smoothness | w_smoothness * p * (1 - min(1, (dv / v_max)^2 + (dgamma / gamma_max)^2)) | [0, 0.1] |
| collision | -collision_penalty on a step with any contact of this follower | {-10, 0} |

Defaults: w_tracking 1, tracking_clip 5 m, w_heading 0.2, w_smoothness 0.1, collision_penalty 10.

## Episode end

* a contact (``termination.end_on_collision``, default True) ends the episode for the whole fleet on that
  step: the followers in the contact are **terminated**; every other follower is **truncated** (its episode
  was cut short by something outside its control, so learners should bootstrap). A leader contact
  truncates every follower (the leader is part of the environment). With ``end_on_collision=False`` the
  colliders are held at their last free pose and the episode goes on;
* truncated (all agents): after ``max_steps`` steps (default: the scenario's horizon).

## Conditions

``conditions`` (:class:`fleet_env.conditions.ConditionsConfig`, all off by default): the target entries of
the observation (e_x .. target_path) come from the last broadcast the follower received (``latency_steps`` old, lost
with probability ``packet_loss``, optionally noisy) and are expressed from its own, optionally noisy, pose.
Rewards, infos and metrics always use the true targets and poses.

## Infos

``infos[agent]``: ``target_pose`` (3,), ``target_velocity`` (v_T, omega_T), ``tracking_error`` [m],
``nearest_vehicle_distance`` [m, centre to centre], ``collision`` (bool, this step, any contact of this
follower), ``command`` (v, gamma) applied, ``reward_terms``, ``broadcast_age`` (steps since the target broadcast this
follower holds was sent; 0 on the ideal link), ``fleet`` (shared: step, formation (N, 2),
reconfiguring, route_progress [0, 1], leader_done) and ``privileged`` = {``obstacle_ellipses``: (M, 5)
enclosing ellipses (cx, cy, A, B, Omega) in the follower's frame} (true shapes; a policy that uses them is
not sensor-only).

## Arguments

``fleet_env.parallel_env(scenario="paper", render_mode=None, **overrides)``: ``overrides`` are
:class:`fleet_env.config.EnvConfig` fields (``scenario_options``, ``max_steps``, ``reward``,
``observation``, ``termination``, ``control``, ``conditions``, ``render``) merged recursively; unknown keys raise ValueError listing
the valid ones.

## Version history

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

import math

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from fleet_env import config as cfgmod
from fleet_env import vehicle as vm
from fleet_env.conditions import Channel
from fleet_env.control.ellipses import ellipse_in_frame, scene_ellipses
from fleet_env.leader import Leader
from fleet_env.scenarios import make_spec
from fleet_env.sensors import Lidar
from fleet_env.world import World


class FleetParallelEnv(ParallelEnv):
    metadata = {"name": "fleet_v2", "render_modes": ["human", "rgb_array"], "render_fps": 10, "is_parallelizable": True}

    def __init__(self, scenario="paper", render_mode: str | None = None, **overrides):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.config = cfgmod.merge(cfgmod.EnvConfig(scenario=scenario), overrides)
        self.spec_ = make_spec(self.config.scenario, self.config.scenario_options)
        self.seeded_layout = bool(getattr(self.spec_, "seeded", True))
        if not self.seeded_layout:  # a fixed layout: build (and validate) it now, once
            self.scenario = self.spec_.build(None)
        self.render_mode = render_mode
        self.n_followers = self.spec_.n_followers
        self.possible_agents = [f"follower_{i}" for i in range(self.n_followers)]
        self.agents: list[str] = []
        self.params = vm.VehicleParams()  # replaced by the scenario's at reset; sets the space bounds now
        self.lidar = Lidar(self.config.observation.lidar)
        self._build_spaces()
        self._np_random = None
        self._renderer = None
        if self.seeded_layout:
            self.scenario = None
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / vm.T_S)))

    # ------------------------------------------------------------------ spaces
    def _build_spaces(self) -> None:
        p, oc = self.params, self.config.observation
        B, k = oc.lidar.n_beams, oc.k_nearest
        v2 = 2.0 * p.v_max
        w_max = 2.0 * p.v_max / p.r_c_min
        K = len(oc.preview_times)
        reach = oc.max_error + v2 * (oc.preview_times[-1] if K else 0.0)  # the farthest preview point
        low = [-oc.max_error, -oc.max_error, -1, -1, -v2, -w_max] + [-reach] * (2 * K) + [0.0, -p.gamma_max] + [0.0] * B
        high = [oc.max_error, oc.max_error, 1, 1, v2, w_max] + [reach] * (2 * K) + [p.v_max, p.gamma_max] + [oc.lidar.max_range] * B
        D = oc.max_vehicle_distance
        low += [-D, -D, -v2, -v2] * k + [0.0]
        high += [D, D, v2, v2] * k + [1.0]
        self._obs_low = np.asarray(low, dtype=np.float32)
        self._obs_high = np.asarray(high, dtype=np.float32)
        names = ["e_x", "e_y", "sin_e_theta", "cos_e_theta", "target_speed", "target_yaw_rate"]
        layout = {name: slice(i, i + 1) for i, name in enumerate(names)}
        layout["target_path"] = slice(6, 6 + 2 * K)
        j = 6 + 2 * K
        layout["speed"], layout["steering"] = slice(j, j + 1), slice(j + 1, j + 2)
        layout["lidar"] = slice(j + 2, j + 2 + B)
        layout["neighbours"] = slice(j + 2 + B, j + 2 + B + 4 * k)
        layout["reconfiguring"] = slice(j + 2 + B + 4 * k, j + 3 + B + 4 * k)
        self.observation_layout = layout
        self._obs_space = spaces.Box(self._obs_low, self._obs_high, dtype=np.float32)
        self._act_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)

    def observation_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self._act_space

    def _check_agent(self, agent) -> None:
        if agent not in self.possible_agents:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")

    @property
    def np_random(self) -> np.random.Generator:
        if self._np_random is None:
            self._np_random, _ = seeding.np_random()
        return self._np_random

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed)
        # ``options`` is accepted for API compatibility and unused: layouts come from the scenario config
        rng = self.np_random
        if self.scenario is None or self.seeded_layout:  # a fixed layout is built once
            self.scenario = self.spec_.build(rng)
        sc = self.scenario
        if sc.n_followers != self.n_followers:
            raise ValueError(f"scenario built {sc.n_followers} followers, the env has {self.n_followers}")
        self.params = sc.vehicle
        self.dt = sc.dt
        self.max_steps = self.config.max_steps or sc.horizon
        self.world = World(sc.scene, sc.vehicle, sc.dt)
        self.world.reset(sc.start_poses())
        ctrl = self.config.control
        self.leader = Leader(sc, ctrl.gains, ctrl.limit_cycle, deadline=self.max_steps)
        self._ellipse_rows = [(complex(cx, cy), A, B, om) for cx, cy, A, B, om in scene_ellipses(sc.scene).tolist()]
        self.step_count = 0
        self.agents = list(self.possible_agents)
        self._prev_cmd = ([0.0] * (self.n_followers + 1),) * 2  # (v, gamma) of every vehicle, last step
        self._sensors = range(1, self.n_followers + 1)  # the followers' vehicles carry the lidars
        self._half_v_max = 0.5 * sc.vehicle.v_max
        self.targets = self.leader.targets(0.0)
        tg = self.targets
        self._preview = self.leader.preview(0.0, self.config.observation.preview_times)
        self.channel = Channel(self.config.conditions, self.n_followers, sc.vehicle.r_c_min)
        self.channel.reset(tg.pose, tg.v, tg.omega, self._preview)
        self._last_contacts = []
        obs, infos, _ = self._observe([False] * self.n_followers, first=True)
        return obs, infos

    def _actions_to_commands(self, actions) -> tuple[list[float], list[float]]:
        """The followers' (v, gamma) commands as lists of floats, agent order; ValueError naming the agent
        for a missing, unknown, wrongly shaped or non-finite action."""
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
        if actions.keys() != set(self.agents):
            unknown = [a for a in actions if a not in self.agents]
            if unknown:
                raise ValueError(f"actions for unknown or inactive agent(s) {unknown}; active agents are {self.agents}")
            raise ValueError(f"missing actions for agent(s) {[a for a in self.agents if a not in actions]}")
        try:
            arr = np.array([actions[a] for a in self.agents], dtype=float)
        except (TypeError, ValueError):
            arr = None
        rows = arr.tolist() if arr is not None and arr.shape == (self.n_followers, 2) else None
        if rows is None or not math.isfinite(sum(a0 + a1 for a0, a1 in rows)):  # a NaN or inf (or overflow)
            for agent in self.agents:  # find the culprit for the message
                a = np.asarray(actions[agent], dtype=float)
                if a.shape != (2,):
                    raise ValueError(f"action for {agent} must have shape (2,), got {a.shape}")
                if not np.all(np.isfinite(a)):
                    raise ValueError(f"action for {agent} is not finite: {a.tolist()}")
        # clip to [-1, 1], then (a0, a1) -> (v, gamma) = ((a0 + 1) v_max / 2, a1 gamma_max)
        half_v, g_max = self._half_v_max, self.params.gamma_max
        v = [(min(max(a0, -1.0), 1.0) + 1.0) * half_v for a0, _ in rows]
        g = [min(max(a1, -1.0), 1.0) * g_max for _, a1 in rows]
        return v, g

    def step(self, actions):
        if not self.agents:
            raise RuntimeError("step() called on an ended episode (or before reset()); call reset() first")
        v_f, g_f = self._actions_to_commands(actions)
        world, leader = self.world, self.leader
        v_L, g_L = leader.command(world.pose[0], float(world.v[0]), float(world.gamma[0]))
        result = world.step([v_L] + v_f, [g_L] + g_f)  # leader first, then the followers
        v_L, g_L = float(world.v[0]), float(world.gamma[0])  # as applied (clipped, or 0 if held)
        leader.after_step(world.pose[0], v_L, g_L, self.dt)
        self.targets = tg = leader.targets(v_L)
        self._preview = leader.preview(v_L, self.config.observation.preview_times)
        if not self.config.conditions.ideal_link:
            self.channel.transmit(tg.pose, tg.v, tg.omega, self._preview, self.np_random)
        self.step_count += 1
        self._last_contacts = result.contacts
        hit = [False] * (self.n_followers + 1)
        for c in result.contacts:
            hit[c.vehicle] = True
        obs, infos, reward = self._observe(hit[1:], first=False)
        rewards = dict(zip(self.agents, reward))
        end = bool(self.config.termination.end_on_collision and any(hit))
        time_up = self.step_count >= self.max_steps
        terminations = {a: end and hit[i + 1] for i, a in enumerate(self.agents)}
        truncations = {a: (end or time_up) and not terminations[a] for a in self.agents}
        if end or time_up:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    # ------------------------------------------------------------------ observation
    def _observe(self, collided: list[bool], first: bool):
        """Observations, infos and rewards (N,) of the current state (``collided``: per follower, this
        step; ``first``: just reset).

        Planar geometry runs on complex numbers: a point is x + iy, a heading is exp(i theta), and a vector
        in a follower's frame is the world vector times conj(exp(i theta)) (one multiply for both axes).
        The lidar is vectorised; the per-follower terms below (targets, neighbours, obstacle ellipses,
        rewards) are a few dozen scalars each, for which Python floats cost a fraction of numpy calls on
        arrays of N.
        """
        p, oc, rc = self.params, self.config.observation, self.config.reward
        world, tg = self.world, self.targets
        pose = world.pose
        n, k = self.n_followers, oc.k_nearest
        P = pose.tolist()
        Z = [complex(x, y) for x, y, _ in P]  # rear axles
        U = [complex(math.cos(th), math.sin(th)) for _, _, th in P]  # headings
        TH = [th for _, _, th in P]
        rng = self.np_random if oc.lidar.noise_std > 0 else None
        path = self._preview
        lidar = self.lidar.scan_at(np.array(Z), np.array(U), p, world.geometry, rng, sensors=self._sensors)
        # plain Python numbers from here on
        ranges = lidar.tolist()
        V, G = world.v.tolist(), world.gamma.tolist()
        T, VT, WT = tg.pose.tolist(), tg.v.tolist(), tg.omega.tolist()
        off, l_b = p.center_offset, p.wheelbase
        centre = [zi + off * ui for zi, ui in zip(Z, U)]  # footprint centres
        # footprint-centre velocities: v along the heading plus omega x offset (omega = v kappa, eq. (1))
        vel = [ui * complex(vi, vi * vm.curvature(gi, l_b) * off) for ui, vi, gi in zip(U, V, G)]
        cond = self.config.conditions
        if cond.ideal_link and cond.ideal_localisation:
            seen = None
        else:  # what the follower sees: the last broadcast it received, from where it thinks it is
            src = tg if cond.ideal_link else self.channel
            me = self.channel.localise(pose[1:], self.np_random)
            path = self._preview if cond.ideal_link else self.channel.path
            seen = (src.pose.tolist(), src.v.tolist(), src.omega.tolist(), me.tolist(), path)
        reconf = 1.0 if self.leader.reconfiguring else 0.0
        hit = [bool(c) for c in collided]
        missing = [oc.max_vehicle_distance, 0.0, 0.0, 0.0] * max(0, k - n)
        rows, terms, reward, ellipses, prev = [], [], [], [], self._prev_cmd
        for i in range(n):
            j = i + 1  # the follower's vehicle index (0 is the leader)
            rot = U[j].conjugate()
            xT, yT, thT = T[i]
            err = (complex(xT, yT) - Z[j]) * rot  # e_x + i e_y
            e_th = thT - TH[j]
            cos_e = math.cos(e_th)
            if seen is None:
                row = [err.real, err.imag, math.sin(e_th), cos_e, VT[i], WT[i]]
                origin, frame = Z[j], rot
            else:
                (xs, ys, ths), (xm, ym, thm) = seen[0][i], seen[3][i]
                origin, frame = complex(xm, ym), complex(math.cos(thm), -math.sin(thm))
                e_seen = (complex(xs, ys) - origin) * frame
                row = [e_seen.real, e_seen.imag, math.sin(ths - thm), math.cos(ths - thm), seen[1][i], seen[2][i]]
                path = seen[4]
            for px, py in path[i].tolist():  # the target's path ahead, in the follower's (believed) frame
                q = (complex(px, py) - origin) * frame
                row += (q.real, q.imag)
            row += (V[j], G[j])
            row += ranges[i]
            # the k nearest other vehicles (leader included), nearest first; ties by index
            dist = sorted([(abs(centre[m] - centre[j]), m) for m in range(n + 1) if m != j])
            for _, m in dist[:k]:
                rel, dv = (centre[m] - centre[j]) * rot, (vel[m] - vel[j]) * rot
                row += (rel.real, rel.imag, dv.real, dv.imag)
            row += missing
            row.append(reconf)
            rows.append(row)
            ellipses.append([ellipse_in_frame(c, A, B, om, Z[j], rot, TH[j]) for c, A, B, om in self._ellipse_rows])
            # reward terms: >= 0 without a contact, shaped inside the proximity p in [0, 1]
            d = abs(err)
            near = 1.0 - min(d, rc.tracking_clip) / rc.tracking_clip
            r_track = rc.w_tracking * near
            r_head = rc.w_heading * near * 0.5 * (1.0 + cos_e)
            if first:
                jerk = 0.0
            else:
                dv_n, dg_n = (V[j] - prev[0][j]) / p.v_max, (G[j] - prev[1][j]) / p.gamma_max
                jerk = min(1.0, dv_n * dv_n + dg_n * dg_n)
            r_smooth = rc.w_smoothness * near * (1.0 - jerk)
            r_coll = -rc.collision_penalty if hit[i] else 0.0
            reward.append(r_track + r_head + r_smooth + r_coll)
            terms.append((d, dist[0][0], {"tracking": r_track, "heading": r_head, "smoothness": r_smooth, "collision": r_coll}))
        self._prev_cmd = (V, G)
        obs = np.array(rows, dtype=np.float32)
        np.minimum(np.maximum(obs, self._obs_low, out=obs), self._obs_high, out=obs)
        leader = self.leader
        fleet = {
            "step": self.step_count,
            "formation": leader.formation.copy(),
            "reconfiguring": leader.reconfiguring,
            "route_progress": min(1.0, leader.progress / max(leader.route.length, 1e-9)),
            "leader_done": leader.done,
            "leader_pose": pose[0].copy(),
        }
        target_pose = tg.pose.copy()
        target_velocity = np.array([VT, WT]).T
        command = np.array([V[1:], G[1:]]).T
        age = self.channel.age.tolist()
        ellipses = np.array(ellipses, dtype=float).reshape(n, len(self._ellipse_rows), 5)
        obs_out, infos = {}, {}
        for i, agent in enumerate(self.agents):
            d, nearest, reward_terms = terms[i]
            obs_out[agent] = obs[i]
            infos[agent] = {
                "target_pose": target_pose[i],
                "target_velocity": target_velocity[i],
                "tracking_error": d,
                "nearest_vehicle_distance": nearest,
                "collision": hit[i],
                "command": command[i],
                "reward_terms": reward_terms,
                "broadcast_age": age[i],
                "fleet": fleet,
                "privileged": {"obstacle_ellipses": ellipses[i]},
            }
        return obs_out, infos, reward

    # ------------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode is None:
            return None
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
