"""The batched engine: K copies of one scenario, stepped together on arrays with a copy axis.

State: poses (K, V, 3), speeds and steering (K, V) (V = N + 1 vehicles, the leader first), the targets
(K, N, ...), every copy's generator. One :meth:`Engine.step` runs named stages:

1. ``_simulate``: actions (K, N, 2) -> commands (:mod:`fleet_env.actions`), the leaders' commands
   (:class:`fleet_env.leader.Leaders`; a one-copy engine on a fixed layout replays them from its tape,
   :mod:`fleet_env.tape`), the kinematics of every vehicle of every copy in one pass
   (:func:`fleet_env.vehicle.step`'s two parts, ``applied_commands`` and ``advance``), contacts in the shared pymunk Spaces
   (:meth:`fleet_env.world.SharedSpace.move`; a single env: its own Space), the leaders' bookkeeping
   (trajectory records, SFR), the targets and their preview, the conditions' link;
2. ``_view``: the named arrays every term reads (:class:`fleet_env.terms.View`), the sensors included;
3. ``_observe``, ``_rewards``: the terms of :mod:`fleet_env.terms`;
4. ``_ends``: terminations (the followers in a contact that ends the episode) and truncations (the others,
   and everyone at ``max_steps``);
5. ``_infos``: numeric arrays with a copy axis.

Each copy's scenario, world (its shapes in a shared Space), running SFR and conditions' channel are its
own; everything random draws from the copy's generator, seeded at :meth:`Engine.reset_copy`. Copy k seeded with s
behaves exactly as a one-copy engine seeded with s (the single env is the one-copy view).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from gymnasium.utils import seeding

from fleet_env import actions as act
from fleet_env import formation as fm
from fleet_env import terms
from fleet_env import vehicle as vm
from fleet_env.conditions import Channel
from fleet_env.frames import in_frames
from fleet_env.control.ellipses import frames_batch, scene_ellipses
from fleet_env.leader import Leader, Leaders
from fleet_env.neighbours import neighbours
from fleet_env.scenarios import make_spec
from fleet_env.seeds import check_seed
from fleet_env.sensors import Lidar
from fleet_env.state import global_state, state_bounds, state_layout
from fleet_env.tape import LeaderTape
from fleet_env.world import SharedSpace, World


@dataclass
class Copy:
    """One copy's own objects (its state arrays live in the :class:`Engine`)."""

    scenario: object
    world: World
    leader: Leader
    channel: Channel
    max_steps: int


@dataclass
class StepOutput:
    """What a step (or reset) of some copies gives: observations (k, N, D) float32, rewards (k, N),
    terminated / truncated (k, N) bool, ``done`` (k,) bool, infos (dict of arrays with a copy axis)."""

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    done: np.ndarray
    infos: dict


class Engine:
    """K copies of the scenario of ``config`` (:class:`fleet_env.config.EnvConfig`)."""

    def __init__(self, config, n_copies: int):
        self.config = config
        self.spec = make_spec(config.scenario, config.scenario_options)
        self.seeded_layout = bool(getattr(self.spec, "seeded", True))
        self.fixed = None if self.seeded_layout else self.spec.build(None)  # a fixed layout: built (and validated) once
        self.n_copies = int(n_copies)
        self.n_followers = self.spec.n_followers
        self.params = vm.VehicleParams() if self.fixed is None else self.fixed.vehicle  # the space bounds
        oc = self.config.observation
        self.lidar = Lidar(oc.lidar)
        self.sensors = [self.lidar]
        self.layout = terms.layout(oc)
        self.obs_low, self.obs_high = terms.bounds(vm.VehicleParams(), oc)
        self.state_layout = state_layout(self.spec.n_followers)
        self.state_low, self.state_high = state_bounds(vm.VehicleParams(), 2.0 * oc.max_vehicle_distance, self.spec.n_followers)
        K, N = self.n_copies, self.n_followers
        V = N + 1
        self.rngs: list[np.random.Generator | None] = [None] * K
        self.copies: list[Copy | None] = [None] * K
        self.pose = np.zeros((K, V, 3))
        self.v, self.gamma = np.zeros((K, V)), np.zeros((K, V))
        self.prev_v, self.prev_gamma = np.zeros((K, V)), np.zeros((K, V))
        self.first = np.ones(K, dtype=bool)  # just reset: no smoothness penalty yet
        self.target_pose, self.target_v, self.target_omega = np.zeros((K, N, 3)), np.zeros((K, N)), np.zeros((K, N))
        self.preview = np.zeros((K, N, len(oc.preview_times), 2))
        self.step_count = np.zeros(K, dtype=int)
        self.max_steps = np.ones(K, dtype=int)
        self.hit = np.zeros((K, V), dtype=bool)
        # the obstacles' enclosing ellipses, rows for the most obstacles a layout of this spec can hold (so
        # the infos keep one shape; rows past a copy's n_obstacles: zeros, not NaN, which slows the angle wrap ~6x)
        self.n_obstacles = np.zeros(K, dtype=int)
        cap = len(self.fixed.scene.obstacles) if self.fixed is not None else int(getattr(self.spec, "max_obstacles", 0))
        self._ell_centre, self._ell_shape = np.zeros((K, cap), dtype=complex), np.zeros((K, cap, 3))
        self._bound_params = None
        self.dt = vm.T_S
        self.action_map = act.ActionMap(self.params, self.dt, config.action.mode)  # (rebuilt by _bind for another model)
        self.trajectories = fm.Trajectories(K)  # the leaders' recorded paths, one row per copy
        self.leaders = Leaders(K, config.control.gains, config.control.limit_cycle, store=self.trajectories)
        self._space_kind = SharedSpace
        # a one-copy engine on a fixed layout replays its leader from a tape (fleet_env.tape); None: always live
        self._tape = LeaderTape() if K == 1 and self.fixed is not None else None
        self._stale = False  # the live Leaders are behind the tape (rebuilt by sync_leader when needed)
        self._pristine = False  # this episode's leader has matched the tape at every step so far
        self.spaces: list[SharedSpace | None] = [None] * -(-K // SharedSpace.SLOTS)  # the copies' pymunk Spaces

    # ------------------------------------------------------------------ reset
    def draw_layout(self, c: int, seed: int | None):
        """Copy ``c``'s generator for its next episode (new from ``seed``, else its own, advanced) and the
        layout drawn from it, changing nothing yet: a scenario that fails to build leaves the copy as it was."""
        seed = check_seed(seed)
        if seed is not None:
            rng, _ = seeding.np_random(seed)
        elif self.rngs[c] is None:
            rng, _ = seeding.np_random()
        else:  # a copy of the copy's generator, which it replaces only once the layout is built
            rng = copy.deepcopy(self.rngs[c])
        sc = self.fixed if self.fixed is not None else self.spec.build(rng)
        if sc.n_followers != self.n_followers:
            raise ValueError(f"scenario built {sc.n_followers} followers, the env has {self.n_followers}")
        return rng, sc

    def reset_copy(self, c: int, seed: int | None = None, layout=None) -> None:
        """A new episode for copy ``c``: from ``seed`` (a new generator), or on with its generator; ``layout``:
        what :meth:`draw_layout` gave for it (drawn already)."""
        rng, sc = self.draw_layout(c, seed) if layout is None else layout
        self.rngs[c] = rng
        self._bind(sc.vehicle, sc.dt, c)
        max_steps = self.config.max_steps or sc.horizon
        shared = None
        S = self._space_kind.SLOTS
        if self.n_copies > 1:  # copies share pymunk Spaces, S to each (a single env: its own)
            g = c // S
            if self.spaces[g] is None:
                self.spaces[g] = self._space_kind(sc.dt)
            shared = self.spaces[g]
        world = World(sc.scene, sc.vehicle, sc.dt, shared=shared, slot=c % S)
        world.reset(sc.start_poses())
        if shared is None:
            self.spaces[0] = world.home
        self.leaders.reset_copy(c, sc, deadline=max_steps)
        leader = Leader(batch=self.leaders, copy=c, sync=self.sync_leader)
        channel = Channel(self.config.conditions, self.n_followers, sc.vehicle.r_c_min)
        self.copies[c] = Copy(sc, world, leader, channel, max_steps)
        self.pose[c], self.v[c], self.gamma[c] = world.pose, world.v, world.gamma
        self.prev_v[c], self.prev_gamma[c] = self.v[c], self.gamma[c]
        self.first[c] = True
        self.step_count[c], self.max_steps[c] = 0, max_steps
        self.hit[c] = False
        self._set_targets(np.array([c]), np.zeros(1))
        channel.reset(self.target_pose[c], self.target_v[c], self.target_omega[c], self.preview[c])
        self._set_obstacles(c, scene_ellipses(sc.scene))
        for s in self.sensors:
            s.set_scene(c, world.geometry)
        if self.tape is not None:
            self._stale = False
            state = self._leader_state(self.pose, self.v, self.gamma)
            self._pristine = self.tape.n < 0 or self.tape.matches(0, state[:3], state[3], state[4])
            if self.tape.n < 0:
                self.tape.record(0, state, None, self.leaders, self)

    def _bind(self, params: vm.VehicleParams, dt: float, c: int) -> None:
        """Every copy shares one vehicle model and step (the kinematics run on all of them at once); a
        one-copy engine takes each episode's."""
        if self._bound_params is None or (self.n_copies == 1 and (params != self._bound_params or float(dt) != self.dt)):
            for s in self.sensors:
                s.bind(self.n_copies, params, self.n_followers + 1, range(1, self.n_followers + 1))
            self._bound_params, self.dt = params, float(dt)
        elif params != self._bound_params or float(dt) != self.dt:
            raise ValueError(f"copy {c}'s scenario has another vehicle model or time step than the others'; "
                             "the copies of one engine must share both")
        self.params = params
        if self.action_map.params != params or self.action_map.dt != self.dt:
            self.action_map = act.ActionMap(params, self.dt, self.config.action.mode)  # (:mod:`fleet_env.actions`)

    def _set_obstacles(self, c: int, ellipses: np.ndarray) -> None:
        M = len(ellipses)
        if M > self._ell_centre.shape[1]:
            grow = M - self._ell_centre.shape[1]
            self._ell_centre = np.pad(self._ell_centre, ((0, 0), (0, grow)))
            self._ell_shape = np.pad(self._ell_shape, ((0, 0), (0, grow), (0, 0)))
        self.n_obstacles[c] = M
        self._ell_centre[c], self._ell_shape[c] = 0.0, 0.0
        self._ell_centre[c, :M] = ellipses[:, 0] + 1j * ellipses[:, 1]
        self._ell_shape[c, :M] = ellipses[:, 2:5]

    def _set_targets(self, idx: np.ndarray | None, v_leader: np.ndarray) -> None:
        """The targets (eq. (2)-(4)) and their preview of the copies ``idx`` (None: all), whose leaders
        drive at ``v_leader`` (k,)."""
        sel = slice(None) if idx is None else idx
        L = self.leaders
        F, rate, accel, goal = L.F[sel], L.rate[sel], L.accel[sel], L.goal[sel]
        tg, preview = fm.batch_targets(self.trajectories, idx, v_leader, F, rate, accel, (goal, self.config.observation.preview_times))
        self.target_pose[sel], self.target_v[sel], self.target_omega[sel], self.preview[sel] = tg.pose, tg.v, tg.omega, preview

    def state(self, idx=None) -> np.ndarray:
        """The global state (k, D) of the copies ``idx`` (None: all): :mod:`fleet_env.state`."""
        return global_state(self, idx)

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray) -> StepOutput:
        """Advance every copy by one step with ``actions`` (K, N, 2) (validated by the caller)."""
        self._simulate(actions)
        return self.output(None, first=False)

    def output(self, idx: np.ndarray | None, first: bool) -> StepOutput:
        """Observations, rewards, ends and infos of the copies ``idx`` (None: all) in their current state."""
        view = self._view(idx)
        obs = self._observe(view)
        reward, reward_terms = terms.rewards(view, self.config.reward)
        terminated, truncated, done = self._ends(idx, first)
        infos = self._infos(idx, view, reward_terms)
        return StepOutput(obs, reward, terminated, truncated, done, infos)

    def _simulate(self, actions: np.ndarray) -> None:
        K, V = self.n_copies, self.n_followers + 1
        p, dt = self.params, self.dt
        v_f, g_f = self.action_map.commands(actions, self.v[:, 1:], self.gamma[:, 1:])
        v_cmd, g_cmd = np.empty((K, V)), np.empty((K, V))
        v_cmd[:, 1:], g_cmd[:, 1:] = v_f, g_f
        v_cmd[:, 0], g_cmd[:, 0] = leader_cmd = self._leader_command()
        self.prev_v, self.prev_gamma = self.v, self.gamma
        v, gamma = vm.applied_commands(v_cmd, g_cmd, self.v, self.gamma, p, dt)  # (vm.step in its parts: the shapes are known)
        pose = vm.advance(self.pose, v, gamma, p, dt)
        self.hit = np.zeros((K, V), dtype=bool)
        S = self._space_kind.SLOTS  # (a single env: its world's own Space)
        results = {g * S + j: r for g, sp in enumerate(self.spaces) for j, r in sp.move(pose[g * S : (g + 1) * S], v[g * S : (g + 1) * S], gamma[g * S : (g + 1) * S]).items()}
        for c, result in results.items():
            if result.contacts:  # held vehicles are back at their last free pose, with v = gamma = 0
                world = self.copies[c].world
                pose[c], v[c], gamma[c] = world.pose, world.v, world.gamma
                for contact in result.contacts:
                    self.hit[c, contact.vehicle] = True
        self.pose, self.v, self.gamma = pose, v, gamma
        self.step_count += 1
        self.first[:] = False
        self._leader_after_step(pose, v, gamma, leader_cmd)  # as applied (clipped, or 0 if held)
        if not self.config.conditions.ideal_link:
            for c, cp in enumerate(self.copies):
                cp.channel.transmit(self.target_pose[c], self.target_v[c], self.target_omega[c], self.preview[c], self.rngs[c])

    # ------------------------------------------------------------------ the leader, live or from the tape
    @property
    def tape(self) -> LeaderTape | None:
        """The leader's tape (:mod:`fleet_env.tape`; None: the leader always runs live). Setting it (None:
        live from now on, a new :class:`LeaderTape`: recorded from the next episode) first brings the live
        leader up to date."""
        return self._tape

    @tape.setter
    def tape(self, value: LeaderTape | None) -> None:
        if value is not None and not isinstance(value, LeaderTape):
            raise ValueError(f"tape must be a LeaderTape or None, got {type(value).__name__}")
        if value is not None and (self.n_copies != 1 or self.fixed is None):
            raise ValueError("only a one-copy engine on a fixed layout can replay its leader from a tape")
        self.sync_leader()
        self._tape, self._pristine = value, False

    @staticmethod
    def _leader_state(pose, v, gamma) -> np.ndarray:
        return np.array([pose[0, 0, 0], pose[0, 0, 1], pose[0, 0, 2], v[0, 0], gamma[0, 0]])

    def _leader_command(self) -> tuple[np.ndarray, np.ndarray]:
        """The leaders' (v, gamma) commands (K,): the tape's next row while this episode follows it."""
        tape = self.tape
        if tape is not None and self._pristine and tape.n > self.step_count[0]:
            self._stale = True  # (the live Leaders did not advance their waypoints and avoidance memory)
            j = int(self.step_count[0]) + 1
            return tape.command[j, :1].copy(), tape.command[j, 1:].copy()
        self.sync_leader()
        return self.leaders.command(self.pose[:, 0], self.v[:, 0], self.gamma[:, 0])

    def _leader_after_step(self, pose, v, gamma, command) -> None:
        """The leaders' bookkeeping and the targets after a step with the applied ``pose``, ``v``, ``gamma``
        (step_count already advanced): the tape's row where the leader's applied state is the recorded one;
        otherwise live (the live leader rebuilt first if it is behind), recorded if the episode is pristine."""
        tape = self.tape
        if tape is not None:
            j = int(self.step_count[0])
            if self._stale:
                if self._pristine and tape.matches(j, pose[0, 0], v[0, 0], gamma[0, 0]):
                    tape.play(j, self.leaders, self)
                    return
                self._pristine = False  # (a contact held the leader): live from here to the episode's end
                self.sync_leader(j - 1)
                prev = tape.state[j - 1]
                self.leaders.command(prev[None, :3], prev[None, 3], prev[None, 4])  # step j's, as it ran
        self.leaders.after_step(pose[:, 0], v[:, 0], gamma[:, 0])
        self._set_targets(None, v[:, 0])
        if tape is not None and self._pristine:
            if self.hit[0, 0]:
                self._pristine = False  # a leader in a contact is not recorded
            elif tape.n == j - 1 and not tape.complete:
                tape.record(j, self._leader_state(pose, v, gamma), (command[0][0], command[1][0]), self.leaders, self)

    def sync_leader(self, through: int | None = None) -> None:
        """Bring the live Leaders up to step ``through`` (default: now) where they are behind the tape:
        the tape's saved leader before it, then the recorded steps after that again (each recomputed command
        checked against the tape). What the tape does not hold (SFR, events, trajectory record) is then the
        live leader's."""
        if not self._stale:
            return
        tape = self.tape
        through = int(self.step_count[0]) if through is None else through
        L = self.leaders
        for j in range(tape.restore(L, through) + 1, through + 1):
            prev, now = tape.state[j - 1], tape.state[j]
            v, g = L.command(prev[None, :3], prev[None, 3], prev[None, 4])
            if v[0] != tape.command[j, 0] or g[0] != tape.command[j, 1]:
                raise RuntimeError(f"the leader's tape disagrees with its live command at step {j}")
            L.after_step(now[None, :3], now[None, 3], now[None, 4])
        self._stale = False

    # ------------------------------------------------------------------ terms
    def _copy_ids(self, idx) -> list[int]:
        return list(range(self.n_copies)) if idx is None else np.asarray(idx).tolist()

    def _view(self, idx) -> terms.View:
        """The named arrays of the copies ``idx`` (None: all; :class:`fleet_env.terms.View`)."""
        sel = slice(None) if idx is None else idx
        pose, v, gamma = self.pose[sel], self.v[sel], self.gamma[sel]
        th = pose[..., 2]
        z = pose[..., 0] + 1j * pose[..., 1]  # rear axles (k, V)
        u = np.cos(th) + 1j * np.sin(th)  # headings
        readings = {s.name: s.measure(z, u, idx, self.rngs) for s in self.sensors}  # noise: copy by copy
        zf = z[:, 1:]
        tp, fpose = self.target_pose[sel], pose[:, 1:]
        self._frames = zf, u[:, 1:].conjugate()
        cond = self.config.conditions
        if cond.ideal_link and cond.ideal_localisation:  # each follower sees its true pose and its target's
            seen_v, seen_w = self.target_v[sel], self.target_omega[sel]
            seen_error, seen_heading_error, path_rel, true_distance, true_cos = in_frames(fpose, tp, self.preview[sel])
        else:
            seen_pose, seen_v, seen_w, me, path = self._seen(sel, tp, pose)
            seen_error, seen_heading_error, path_rel, _, _ = in_frames(me, seen_pose, path)
            _, _, _, true_distance, true_cos = in_frames(fpose, tp, path[:, :, :0])
        first = self.first[sel][:, None]
        am = self.action_map
        dv = (v[:, 1:] - self.prev_v[sel, 1:]) * (1.0 / am.dv)
        dg = (gamma[:, 1:] - self.prev_gamma[sel, 1:]) * (1.0 / am.dgamma)
        jerk = np.where(first, 0.0, np.minimum(1.0, 0.5 * (dv * dv + dg * dg)))
        neighbours, nearest = self._neighbours(z, u, v, gamma)
        self._nearest = nearest
        reconf = self.leaders.reconfiguring[sel].astype(float)
        self._ages = self._broadcast_ages(idx, len(pose))
        return terms.View(
            seen_error=seen_error, seen_heading_error=seen_heading_error, seen_speed=seen_v, seen_yaw_rate=seen_w,
            path=path_rel, speed=v[:, 1:], steering=gamma[:, 1:],
            sensors=readings, neighbours=neighbours, reconfiguring=reconf, broadcast_age=self._ages * self.dt,
            true_distance=true_distance, true_cos_heading_error=true_cos, jerk=jerk,
            collided=self.hit[sel, 1:],
        )

    def _seen(self, idx, tp: np.ndarray, pose: np.ndarray):
        """What each follower knows of its target (pose, v, omega, path) and where it believes it is
        (conditions other than ideal: see :mod:`fleet_env.conditions`)."""
        cond = self.config.conditions
        seen_pose, seen_v, seen_w, me, path = (np.empty_like(a) for a in (tp, self.target_v[idx], self.target_omega[idx], pose[:, 1:], self.preview[idx]))
        for j, c in enumerate(np.arange(self.n_copies)[idx].tolist()):
            ch = self.copies[c].channel
            if cond.ideal_link:
                seen_pose[j], seen_v[j], seen_w[j], path[j] = self.target_pose[c], self.target_v[c], self.target_omega[c], self.preview[c]
            else:
                seen_pose[j], seen_v[j], seen_w[j], path[j] = ch.pose, ch.v, ch.omega, ch.path
            me[j] = ch.localise(pose[j, 1:], self.rngs[c])
        return seen_pose, seen_v, seen_w, me, path

    def _broadcast_ages(self, idx, k: int) -> np.ndarray:
        """Each follower's broadcast age (k, N) [steps]: how long ago the one it holds was sent."""
        if self.config.conditions.ideal_link:  # (no broadcast is ever late)
            return np.zeros((k, self.n_followers), dtype=int)
        return np.array([self.copies[c].channel.age for c in self._copy_ids(idx)])

    def _neighbours(self, z, u, v, gamma):
        """(dx, dy, dvx, dvy) of each follower's k nearest other vehicles (leader included; nearest first,
        ties by index) in its frame, footprint centre to centre, and the nearest one's distance
        (:func:`fleet_env.neighbours.neighbours`)."""
        p, oc = self.params, self.config.observation
        return neighbours(z, u, v, gamma, p.center_offset, p.wheelbase, oc.k_nearest, oc.max_vehicle_distance)

    def _observe(self, view: terms.View) -> np.ndarray:
        obs = terms.observe(view, np.empty(view.speed.shape + self.obs_low.shape, dtype=np.float32))
        return np.minimum(np.maximum(obs, self.obs_low, out=obs), self.obs_high, out=obs)

    def _ends(self, idx, first: bool):
        """(terminated, truncated) (k, N) and done (k,): a contact (``end_on_collision``) terminates the
        followers in it and truncates the others; the horizon truncates everyone."""
        sel = slice(None) if idx is None else idx
        hit = self.hit[sel]
        if first:
            z = np.zeros(hit[:, 1:].shape, dtype=bool)
            return z, z.copy(), np.zeros(len(hit), dtype=bool)
        end = bool(self.config.termination.end_on_collision) & hit.any(axis=1)
        time_up = self.step_count[sel] >= self.max_steps[sel]
        terminated = end[:, None] & hit[:, 1:]
        truncated = (end | time_up)[:, None] & ~terminated
        return terminated, truncated, end | time_up

    def _infos(self, idx, view: terms.View, reward_terms: dict) -> dict:
        """Numeric infos with a copy axis, one level of named arrays (see the env docstring's table)."""
        sel = slice(None) if idx is None else idx
        L = self.leaders
        pose = self.pose[sel]
        k, V = pose.shape[:2]
        zf, rot = self._frames  # (the view's: the followers' positions and exp(-i theta))
        ellipses = frames_batch(self._ell_centre[sel], self._ell_shape[sel], zf, pose[:, 1:, 2], rot, self.n_obstacles[sel])  # (rows past a copy's obstacles: zeros)
        tv = np.empty((k, V - 1, 2))
        tv[..., 0], tv[..., 1] = self.target_v[sel], self.target_omega[sel]
        cmd = np.empty((k, V - 1, 2))
        cmd[..., 0], cmd[..., 1] = self.v[sel, 1:], self.gamma[sel, 1:]
        return {
            "target_pose": self.target_pose[sel].copy(),
            "target_velocity": tv,
            "tracking_error": view.true_distance,
            "nearest_vehicle_distance": self._nearest,
            "collision": view.collided.copy(),
            "command": cmd,
            **{f"reward_{name}": value for name, value in reward_terms.items()},
            "broadcast_age": self._ages.copy(),
            "step": self.step_count[sel].copy(),
            "formation": L.F[sel].copy(),
            "reconfiguring": L.reconfiguring[sel].copy(),
            "route_progress": L.route_progress()[sel],
            "leader_done": L.done[sel].copy(),
            "leader_pose": pose[:, 0].copy(),
            "obstacle_ellipses": ellipses,
            "n_obstacles": self.n_obstacles[sel].copy(),
        }
