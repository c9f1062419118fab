"""The leader (part of the environment, not an agent): waypoints, limits, avoidance, reconfiguration (SPEC 7).

Each step the leader

1. tracks its current waypoint as a static target with the Lyapunov law (SPEC 5; switching to the next
   waypoint within ``waypoint_threshold``), or follows a limit cycle around an obstacle that blocks the way
   (SPEC 6, oracle ellipses);
2. obeys the leader limits of Sec. V-C: speed <= corrected eq. (29) and the curvature-aware bound with the
   SFR rates, turning radius >= eq. (30), with l_m over *all* the scenario's formations (any stretch of the
   recorded path may later carry any of them: a line driven at the line's radius bound would put the
   triangle's inner target past the turn's centre once the triangle is restored); and drives smoothly
   (acceleration <= ``ACCEL``, braking <= ``DECEL`` unless a bound needs more, steering rate <= ``STEER_RATE``);
3. after the physics step, records its arc in the trajectory buffer (SPEC 2), advances the SFR (SPEC 3),
   and decides on reconfigurations: it asks for the narrow formation when a stretch of route that the
   nominal formation cannot pass (an obstacle within the formation's width, or a planned corridor) comes
   within ``lookahead`` metres, and for the nominal one once the rearmost target has passed it.
   A reconfiguration always runs to completion before the next starts, so each one starts from the
   formation its matrix was certified for, and one starts only if it can finish before the route's end
   and the episode's ``deadline``.

:class:`Leaders` steps the leaders of K copies together on arrays (waypoints, progress, limits, avoidance,
the decisions to reconfigure); a running SFR is its copy's own object, and all running ones advance together
(:func:`fleet_env.formation.step_all`, :func:`step_scales`). :class:`Leader` is one copy's view
(or a leader of its own).

The SFR runs on a clock per metre the leader drives (:mod:`fleet_env.formation.clock`): it starts from
rest and changes smoothly, keeps every rate within the scenario's ``max_rate`` and every target moving
forward, and keeps every target's curvature within 1 / (steering_margin r_c_min) on every layout (the
reconfiguration pauses while the leader turns at its limit). The formation still follows its certified
path in formation coordinates: only its timing changes. The leader limits of eq. (29)-(30) are computed
for steering_margin r_c_min, so a follower on a target that turns at the bound still has steering to
correct errors. While a reconfiguration runs the leader keeps at least ``CRAWL`` m/s, so it always
finishes; before a narrow zone the leader slows so as to reach the zone when the narrow formation has
settled (a bounded wait instead of a stop; a slower leader lets the clock run faster per metre, up to the
curvature bound).
"""

from __future__ import annotations

import math

import numpy as np

from fleet_env import vehicle as vm
from fleet_env import formation as fm
from fleet_env.formation.clock import GOAL_AHEAD, TimeScale, schedule, step_scales
from fleet_env.formation.limits import limits_for_offset, speed_bound
from fleet_env.formation.targets import path_slopes
from fleet_env.control.ellipses import inflate, scene_ellipses
from fleet_env.control.limit_cycle import AvoidanceSelector, LimitCycleConfig, avoidance_command, ellipse_distance
from fleet_env._jit import kernel
from fleet_env.control.lyapunov import LyapunovGains, law, pose_errors
from fleet_env.scenarios.base import NarrowZone, Scenario

_PASS_MARGIN = 2.0  # [m] the rearmost target must clear a narrow zone by this much
_WAIT_MARGIN = 2.0  # [m] the narrow formation should have settled this far before a narrow zone
CRAWL = 0.3  # [m/s] the leader's least speed while a reconfiguration runs or it waits for one
ACCEL, DECEL = 0.5, 1.0  # [m/s^2] the leader's comfortable acceleration and braking
STEER_RATE = 0.2  # [rad/s] the leader's comfortable steering rate
_STOP_DISTANCE = 0.3  # [m] the route is done when the leader is this close to a final waypoint with v = 0
_STOPPED = 0.05  # [m/s] ... or has come to rest within the waypoint threshold of it
_PASSED_RADIUS = 6.0  # [m] a waypoint the leader has driven past within this distance counts as reached


class Route:
    """The polyline start -> waypoints (its arc-length projection: :meth:`Leaders._project`)."""

    def __init__(self, start_xy, waypoints):
        pts = np.asarray([start_xy] + [(w.x, w.y) for w in waypoints], dtype=float)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
        self.points = pts[keep]
        seg = np.diff(self.points, axis=0)
        self.lengths = np.linalg.norm(seg, axis=1)
        self.cum = np.concatenate([[0.0], np.cumsum(self.lengths)])
        self.length = float(self.cum[-1])

    def sample(self, step: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
        """Points (K, 2) every ``step`` metres along the route and their arc lengths (K,)."""
        s = np.linspace(0.0, self.length, max(2, int(self.length / step) + 1))
        k = np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.lengths) - 1)
        t = (s - self.cum[k]) / self.lengths[k]
        return self.points[k] + t[:, None] * (self.points[k + 1] - self.points[k]), s


def obstacle_zones(route: Route, ellipses: np.ndarray, reach: float) -> list[NarrowZone]:
    """Stretches of route where an (inflated) obstacle ellipse comes within ``reach`` [m] of the route:
    the nominal formation, whose targets reach ``reach`` metres sideways, cannot pass there."""
    zones = []
    if len(ellipses) == 0 or route.length == 0:
        return zones
    pts, s = route.sample()
    close = ellipse_distance(ellipses[None], pts) < reach  # (points, ellipses)
    for k in np.flatnonzero(close.any(axis=0)).tolist():
        at = np.flatnonzero(close[:, k])
        zones.append(NarrowZone(float(s[at[0]]) - float(ellipses[k, 2]), float(s[at[-1]]) + float(ellipses[k, 2]), f"obstacle {k}"))
    return zones


class _Plan:
    """One copy's episode plan, fixed at reset (zones, limits, reconfiguration schedules), and its rare,
    per-reconfiguration state (the SFR and its time scale, the events)."""

    def __init__(self, sc: Scenario, limit_cycle: LimitCycleConfig, deadline: int | None):
        self.sc, self.deadline = sc, deadline
        p = sc.vehicle
        self.route = Route(sc.leader_start[:2], sc.route)
        self.ellipses = inflate(scene_ellipses(sc.scene), p.enclosing_radius + limit_cycle.margin)
        nominal = sc.formations[sc.nominal]
        reach = float(np.max(np.abs(nominal[:, 1])))
        zones = list(sc.zones)
        if sc.narrow is not None and sc.narrow != sc.nominal:
            narrow_reach = float(np.max(np.abs(sc.formations[sc.narrow][:, 1])))
            if reach > narrow_reach:
                zones += obstacle_zones(self.route, self.ellipses, reach)
        self.zones = sorted(zones, key=lambda z: z.s_start)
        # eq. (29)-(30) for r_c_min times the steering margin: the targets then turn at most 1 / (margin r_c_min)
        self.kappa_limit = 1.0 / (sc.steering_margin * p.r_c_min)
        self.limits = limits_for_offset(max(float(np.abs(F[:, 1]).max()) for F in sc.formations.values()), p.v_max, sc.steering_margin * p.r_c_min)
        self.prefill = float(max(-np.min(F[:, 0]) for F in sc.formations.values())) + 10.0
        # each reconfiguration's duration (until |E| <= the tolerance) and settling time (5 % of |E0|) on
        # the wall clock, with the clock of TimeScale and the leader driving straight at its cruise speed
        self.duration, self.settle = {}, {}
        for (a, b), A in sc.matrices.items():
            self.duration[(a, b)], self.settle[(a, b)] = schedule(A, sc.formations[a], sc.formations[b], sc.sfr_tolerance, sc.max_rate, sc.dt,
                                                                  min(sc.leader_speed, self.limits.v_max), self.kappa_limit)
        # route length the leader covers while the nominal formation is restored (so as not to start a
        # restore that cannot finish before the next narrow zone)
        self.restore_length = 0.0
        if sc.narrow is not None and sc.narrow != sc.nominal:
            self.restore_length = sc.leader_speed * self.duration[(sc.narrow, sc.nominal)]
        self.formation_name = sc.nominal
        self.sfr: fm.Reconfiguration | None = None
        self.sfr_target: str | None = None
        self.source: str | None = None  # the formation the running SFR started from
        self.scale: TimeScale | None = None  # its time scale
        self.E0 = 0.0  # and its initial error norm
        self.events: list[dict] = []  # reconfiguration log: start/end step, from, to

    def can_finish(self, a: str, b: str, step_count: int, progress: float) -> bool:
        """A change from ``a`` to ``b`` started now ends before the deadline and the route's end."""
        t = self.duration[(a, b)]
        if self.deadline is not None and step_count + t / self.sc.dt > self.deadline:
            return False
        return self.route.length - progress >= self.sc.leader_speed * t + _STOP_DISTANCE

    def settled_narrow(self) -> bool:
        """The narrow formation is in place: done, or within 5 % of its initial error (SPEC 3's settling)."""
        if self.sfr is None:
            return self.formation_name == self.sc.narrow
        return self.sfr_target == self.sc.narrow and self.sfr.error_norm <= 0.05 * self.E0

    def zone_cap(self, zone: NarrowZone, progress: float) -> float:
        """Before the narrow zone ``zone`` (whose narrow formation has not settled): the speed that brings
        the leader to it (less ``_WAIT_MARGIN``) no sooner than the settling time, at least ``CRAWL``."""
        narrow = self.sc.narrow
        gap = zone.s_start - _WAIT_MARGIN - progress
        if self.sfr is None or self.sfr_target != narrow:  # not started, or a restore still runs
            start = self.sfr_target or self.formation_name
            return max(CRAWL, gap / self.duration.get((start, narrow), 1.0))
        t_left = self.settle[(self.source, narrow)] - self.sfr.elapsed
        return max(CRAWL, gap / t_left) if t_left > 1e-3 else math.inf


class Leaders:
    """The leaders of K copies (see the module docstring), stepped together: :meth:`command` before the
    physics step and :meth:`after_step` after it, on arrays (K, ...). Copy c's episode starts at
    :meth:`reset_copy`; its trajectory is row c of ``store`` (its own by default).

    State in arrays: waypoint index, route progress, done, the formation F with its rate F', F'' and the
    formation it changes to (K, N, 2), ``reconfiguring`` (K,), the avoidance selector's memory. Each copy's
    running SFR is its plan's Python object; the running ones advance together (:func:`fleet_env.formation.step_all`),
    and their time scales, rates and accelerations are set together (:meth:`_scale`). All copies share one
    vehicle model and one step.

    A one-copy engine on a fixed layout replays these arrays from a tape (:mod:`fleet_env.tape`): a new
    array that changes during an episode and is read outside this class goes into
    ``fleet_env.tape.LEADER_FIELDS`` (``tests/test_tape.py`` fails until it is sorted).
    """

    def __init__(self, n_copies: int, gains: LyapunovGains, limit_cycle: LimitCycleConfig, store: fm.Trajectories | None = None):
        K = self.n_copies = int(n_copies)
        self.gains, self.lc = gains, limit_cycle
        self.store = store if store is not None else fm.Trajectories(K)
        self.plans: list[_Plan | None] = [None] * K
        self.selector = AvoidanceSelector(limit_cycle, K)
        self.params: vm.VehicleParams | None = None
        self.waypoints = np.full((K, 0, 4), np.nan)  # x, y, theta, v
        self.n_waypoints = np.ones(K, dtype=int)
        self.segments = np.full((K, 0, 7), np.nan)  # route segments: start x, y, direction x, y, length, length^2, cum
        self.n_segments = np.zeros(K, dtype=int)
        self.route_length = np.zeros(K)
        self.ellipses = np.full((K, 0, 5), np.nan)  # inflated obstacle ellipses (oracle)
        self.zones = np.full((K, 0, 2), np.nan)  # narrow zones: s_start, s_end
        names = ("threshold", "speed", "lookahead", "restore", "v_limit", "gamma_limit", "gamma_turn")
        self.scalars = {name: np.zeros(K) for name in names}  # each copy's scenario constants
        self.turn_kappas = np.zeros((K, 2))
        self.has_narrow = np.zeros(K, dtype=bool)
        self.at_narrow = np.zeros(K, dtype=bool)  # the formation (not changing) is the narrow one
        self.waypoint = np.zeros(K, dtype=int)
        self.progress, self.segment = np.zeros(K), np.zeros(K, dtype=int)
        self.done = np.zeros(K, dtype=bool)
        self.step_count = np.zeros(K, dtype=int)
        self.reconfiguring = np.zeros(K, dtype=bool)
        self.F = self.rate = self.accel = self.goal = None  # (K, N, 2), at the first reset

    # ------------------------------------------------------------------ episodes
    def reset_copy(self, c: int, scenario: Scenario, deadline: int | None = None) -> None:
        """Copy ``c``'s leader starts ``scenario`` (its trajectory record, waypoints, plan, memory)."""
        sc = scenario
        N = sc.n_followers
        if self.params is not None and self.n_copies > 1 and (sc.vehicle != self.params or float(sc.dt) != self.dt or self.F.shape[1] != N):
            raise ValueError(f"copy {c}'s scenario has another vehicle model, step or number of followers than the other copies' leaders")
        self.params, self.dt = sc.vehicle, float(sc.dt)
        plan = self.plans[c] = _Plan(sc, self.lc, deadline)
        if self.F is None or self.F.shape[1] != N:
            self.F, self.rate, self.accel, self.goal = (np.zeros((self.n_copies, N, 2)) for _ in range(4))
        self.store.reset(c, sc.leader_start, prefill=plan.prefill, keep=plan.prefill)
        self.waypoints = _put(self.waypoints, c, np.array([(w.x, w.y, w.theta, w.v) for w in sc.route], dtype=float).reshape(-1, 4))
        self.n_waypoints[c] = len(sc.route)
        r = plan.route
        seg = np.column_stack([r.points[:-1], np.diff(r.points, axis=0), r.lengths, r.lengths**2, r.cum[:-1]]).reshape(-1, 7)
        self.segments = _put(self.segments, c, seg)
        self.n_segments[c], self.route_length[c] = len(seg), r.length
        self.ellipses = _put(self.ellipses, c, plan.ellipses)
        self.zones = _put(self.zones, c, np.array([(z.s_start, z.s_end) for z in plan.zones], dtype=float).reshape(-1, 2))
        lim, p = plan.limits, sc.vehicle
        g_lim = math.atan(p.wheelbase / lim.r_c_min)  # eq. (30)
        g_turn = g_lim if sc.leader_turn_radius is None else math.atan(p.wheelbase / max(lim.r_c_min, sc.leader_turn_radius))
        values = (sc.waypoint_threshold, sc.leader_speed, sc.lookahead, plan.restore_length, lim.v_max, g_lim, g_turn)
        for name, value in zip(self.scalars, values):
            self.scalars[name][c] = value
        self.turn_kappas[c] = lim.kappa_max, -lim.kappa_max  # the sharpest allowed turn, either way
        self.has_narrow[c] = sc.narrow is not None and sc.narrow != sc.nominal
        self.at_narrow[c] = sc.nominal == sc.narrow
        self.waypoint[c], self.progress[c], self.segment[c] = 0, 0.0, 0
        self.done[c], self.step_count[c], self.reconfiguring[c] = False, 0, False
        self.selector.reset([c])
        self._set_formation(c, sc.formations[sc.nominal].copy())

    def _set_formation(self, c: int, F: np.ndarray) -> None:
        """Copy c's formation F where no SFR runs: at rest (zero rate and acceleration), its own goal (a
        running SFR's arrays are set by :meth:`_scale`)."""
        self.F[c], self.rate[c], self.accel[c], self.goal[c] = F, 0.0, 0.0, F

    # ------------------------------------------------------------------ control
    def command(self, pose: np.ndarray, v_prev: np.ndarray, gamma_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(v, gamma) (K,) for the leaders at ``pose`` (K, 3) that drove (v_prev, gamma_prev) (K,) last step:
        the waypoint law (:func:`_waypoint_law`), then a limit cycle where an obstacle blocks the way, then
        the limits (:func:`_limited`)."""
        p, k, g = self.params, self.scalars, self.gains
        K = self.n_copies
        pose = np.ascontiguousarray(pose, dtype=float)
        v_prev, gamma_prev = np.ascontiguousarray(v_prev, dtype=float), np.ascontiguousarray(gamma_prev, dtype=float)
        wp, v, gamma = np.empty((K, 4)), np.empty(K), np.empty(K)
        _waypoint_law(self.waypoints, self.n_waypoints, self.waypoint, pose, v_prev, k["threshold"], self.reconfiguring, self.done,
                      g.K_d, g.K_l, g.K_o, g.K_x, g.K_RT, g.K_theta, g.eps, g.e_theta_max, p.v_max, p.gamma_max, p.wheelbase, wp, v, gamma)
        v_safe = np.minimum(k["v_limit"], speed_bound(self.F[..., 1], self.rate, self.turn_kappas, p.v_max))  # eq. (21), (29): hard bounds
        v_cap = np.minimum(np.minimum(k["speed"], self._zone_caps()), v_safe)  # with the plan's caps
        avoiding = np.zeros(K, dtype=bool)
        live = np.flatnonzero(~self.done) if self.done.any() else np.arange(K)
        avoid, ellipse, m = self.selector.select(self.ellipses[live], pose[live], wp[live, :2], rows=live)
        if avoid.any():
            a = live[avoid]
            v[a], gamma[a] = avoidance_command(ellipse[avoid], pose[a], v_cap[a], m[avoid], self.lc, p, gamma_max=k["gamma_limit"][a])
            avoiding[a] = True
        g_max = np.where(avoiding, k["gamma_limit"], k["gamma_turn"])  # wider turns keep the targets apart (the scenario's choice)
        _limited(v, gamma, v_prev, gamma_prev, v_cap, v_safe, self.reconfiguring, self.done, g_max, self.dt)
        return v, gamma

    def _zone_caps(self) -> np.ndarray:
        """Each leader's speed cap before a narrow zone whose narrow formation has not settled
        (:meth:`_Plan.zone_cap`, for the first zone whose approach it is in), inf elsewhere."""
        caps = np.full(self.n_copies, math.inf)
        if not self.has_narrow.any():
            return caps
        la, s = self.scalars["lookahead"][:, None], self.progress[:, None]
        inside = (self.zones[..., 0] - la <= s) & (s <= self.zones[..., 1])
        for c in np.flatnonzero(self.has_narrow & inside.any(axis=1)).tolist():
            plan = self.plans[c]
            if not plan.settled_narrow():
                caps[c] = plan.zone_cap(plan.zones[int(inside[c].argmax())], float(self.progress[c]))
        return caps

    # ------------------------------------------------------------------ bookkeeping
    def after_step(self, pose: np.ndarray, v: np.ndarray, gamma: np.ndarray) -> None:
        """Record the step every leader actually made (poses (K, 3), v and gamma (K,) as applied), advance
        the SFRs, decide on reconfigurations."""
        dt = self.dt
        self.step_count += 1
        self.store.extend(vm.curvature(gamma, self.params.wheelbase), v * dt)
        self._project(pose[:, 0], pose[:, 1])
        running = np.flatnonzero(self.reconfiguring).tolist()
        fm.step_all([self.plans[c].sfr for c in running], dt)
        for c in running:
            plan = self.plans[c]
            if plan.sfr.done:
                F = plan.sfr.formation
                plan.formation_name = plan.sfr_target
                plan.events[-1]["end_step"] = int(self.step_count[c])
                plan.sfr, plan.sfr_target = None, None
                self.reconfiguring[c] = False
                self.at_narrow[c] = plan.formation_name == plan.sc.narrow
                self._set_formation(c, F)
        # (the formations of the copies still reconfiguring are set below, with their new time scales)
        for c in np.flatnonzero(self._changes()).tolist():
            self._start(c)
        running = np.flatnonzero(self.reconfiguring)
        if len(running):
            self._scale(running, v[running])

    def _scale(self, rows: np.ndarray, v: np.ndarray) -> None:
        """The SFRs running in the copies ``rows`` set their time scales for the next step from their
        leaders' speeds ``v`` (k,); their formations, rates, accelerations and goals
        (:func:`fleet_env.formation.motion_all`) go into the arrays."""
        plans = [self.plans[c] for c in rows.tolist()]
        sfrs = [p.sfr for p in plans]
        U = fm.unscaled_rates(sfrs)
        F = np.stack([r.formation for r in sfrs])
        kappa, slope, ahead = path_slopes(self.store, rows, F[..., 0], U[..., 1] != 0.0, GOAL_AHEAD)
        step_scales([p.scale for p in plans], self.dt, U, np.stack([r.A for r in sfrs]), F[..., 1], kappa, slope, v, ahead)
        for r, p in zip(sfrs, plans):
            r.set_speed(p.scale.sigma, p.scale.rate)
        self.F[rows], self.rate[rows], self.accel[rows], self.goal[rows] = fm.motion_all(sfrs)

    def _project(self, x: np.ndarray, y: np.ndarray) -> None:
        """Progress: the arc length of the closest point on route segments k .. k + 2 from the last one k
        (monotone; a later one only if closer by more than 1e-12 m), every copy at once (:func:`_project`)."""
        if self.segments.shape[1]:
            _project(self.segments, self.n_segments, np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(y, dtype=float), self.progress, self.segment)

    def _changes(self) -> np.ndarray:
        """The copies (K,) bool whose leader wants the other formation now, where the change can finish
        before the route's end and the deadline. The narrow one from ``lookahead`` before a zone until the
        rearmost target has passed it, and also between two zones too close together to restore the
        nominal formation in between; the nominal one elsewhere."""
        idle = self.has_narrow & ~self.reconfiguring
        if not idle.any():
            return idle
        k, s = self.scalars, self.progress[:, None]
        z0, z1 = self.zones[..., 0], self.zones[..., 1]
        rear = self.F[..., 0].min(axis=1)[:, None]
        la = k["lookahead"][:, None]
        approach = (z0 - la <= s) & (s + rear <= z1 + _PASS_MARGIN)
        between = self.at_narrow[:, None] & (s < z0) & (z0 <= s + la + k["restore"][:, None])
        want_narrow = (approach | between).any(axis=1)
        change = idle & (want_narrow != self.at_narrow)
        for c in np.flatnonzero(change).tolist():
            plan = self.plans[c]
            want = plan.sc.narrow if want_narrow[c] else plan.sc.nominal
            change[c] = plan.can_finish(plan.formation_name, want, int(self.step_count[c]), float(self.progress[c]))
        return change

    def _start(self, c: int) -> None:
        """Copy c's leader starts the change to the other formation (a reconfiguration runs to completion
        before the next starts, from the formation its matrix was certified for)."""
        plan = self.plans[c]
        sc = plan.sc
        want = sc.nominal if plan.formation_name == sc.narrow else sc.narrow
        A = sc.matrices[(plan.formation_name, want)]
        plan.sfr = fm.Reconfiguration(A, self.F[c].copy(), sc.formations[want], tol=sc.sfr_tolerance, speed=0.0)
        plan.sfr_target, plan.source = want, plan.formation_name
        plan.scale = TimeScale(sc.max_rate, plan.kappa_limit)
        plan.E0 = plan.sfr.error_norm
        plan.events.append({"from": plan.formation_name, "to": want, "start_step": int(self.step_count[c]), "end_step": None})
        self.reconfiguring[c] = True

    def route_progress(self) -> np.ndarray:
        """Each leader's progress along its route, 0 .. 1 (K,)."""
        return np.minimum(1.0, self.progress / np.maximum(self.route_length, 1e-9))


def _put(arr: np.ndarray, c: int, values: np.ndarray) -> np.ndarray:
    """``arr`` (K, cap, ...) with row c's first rows ``values`` and NaN after them (grown if needed)."""
    m = len(values)
    if m > arr.shape[1]:
        arr = np.concatenate([arr, np.full((arr.shape[0], m - arr.shape[1]) + arr.shape[2:], np.nan)], axis=1)
    arr[c] = np.nan
    arr[c, :m] = values
    return arr


class Leader:
    """One leader (copy ``copy`` of a :class:`Leaders`, or a leader of its own driving ``scenario``): the
    batch's state seen for one copy. ``command`` and ``after_step`` step a leader of its own. ``sync`` (the
    engine's, where a tape replays the leader: :mod:`fleet_env.tape`) brings the live objects up to date
    before what only they hold is read (events, formation name, trajectory record, targets): read those
    again after a step rather than keeping them. An env's leader is stepped by the env, not by
    :meth:`command` / :meth:`after_step`."""

    def __init__(self, scenario: Scenario | None = None, gains: LyapunovGains | None = None, limit_cycle: LimitCycleConfig | None = None,
                 deadline: int | None = None, *, batch: Leaders | None = None, copy: int = 0, sync=None):
        if batch is None:
            batch = Leaders(1, gains, limit_cycle)
            batch.reset_copy(0, scenario, deadline)
        self._batch, self._c, self._sync = batch, copy, sync

    def _live(self) -> Leaders:
        if self._sync is not None:
            self._sync()
        return self._batch

    plan = property(lambda self: self._live().plans[self._c], doc="The episode's plan with its running SFR and events.")
    sc = property(lambda self: self._batch.plans[self._c].sc)  # (fixed for the episode)
    route = property(lambda self: self._batch.plans[self._c].route)
    zones = property(lambda self: self._batch.plans[self._c].zones)
    events = property(lambda self: self._live().plans[self._c].events)
    formation_name = property(lambda self: self._live().plans[self._c].formation_name)
    formation = property(lambda self: self._batch.F[self._c].copy(), doc="The formation F (N, 2) now.")
    formation_rate = property(lambda self: self._batch.rate[self._c].copy(), doc="F' (N, 2): zeros when none runs.")
    reconfiguring = property(lambda self: bool(self._batch.reconfiguring[self._c]))
    done = property(lambda self: bool(self._batch.done[self._c]))
    progress = property(lambda self: float(self._batch.progress[self._c]))
    step_count = property(lambda self: int(self._batch.step_count[self._c]))
    buffer = property(lambda self: fm.TrajectoryBuffer.view(self._live().store, self._c), doc="The recorded trajectory.")

    def limits(self) -> fm.LeaderLimits:
        """Eq. (29)-(30) with l_m over all the scenario's formations (fixed for the episode)."""
        return self._batch.plans[self._c].limits

    def _own(self) -> Leaders:
        if self._batch.n_copies != 1 or self._sync is not None:
            raise RuntimeError("this Leader is a view of a batch (an env's leader): the batch steps it "
                               "(Leaders.command / after_step); for a leader of your own, Leader(scenario, gains, limit_cycle)")
        return self._batch

    def command(self, pose, v_prev: float = 0.0, gamma_prev: float = 0.0) -> tuple[float, float]:
        """(v, gamma) for the leader at ``pose`` = (x, y, theta) that drove (v_prev, gamma_prev) last step."""
        v, gamma = self._own().command(np.asarray(pose, dtype=float).reshape(1, 3), np.array([float(v_prev)]), np.array([float(gamma_prev)]))
        return float(v[0]), float(gamma[0])

    def after_step(self, pose, v: float, gamma: float, dt: float | None = None) -> None:
        """Record the step the leader actually made, advance the SFR, decide on reconfigurations (``dt``:
        the scenario's, which it must equal)."""
        batch = self._own()
        if dt is not None and float(dt) != batch.dt:
            raise ValueError(f"dt {dt} differs from the scenario's {batch.dt}")
        batch.after_step(np.asarray(pose, dtype=float).reshape(1, 3), np.array([float(v)]), np.array([float(gamma)]))

    def formation_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(F, F', F'', the formation F changes to) (N, 2) each: zeros and F itself when none runs."""
        b, c = self._batch, self._c
        return b.F[c].copy(), b.rate[c].copy(), b.accel[c].copy(), b.goal[c].copy()

    def preview(self, v_leader: float, times) -> np.ndarray:
        """Where each target will be ``times`` [s] ahead (world frame, (N, K, 2)):
        :func:`fleet_env.formation.batch_preview` for this leader."""
        F, rate, _, goal = self.formation_state()
        return fm.batch_preview(self._live().store, np.array([self._c]), np.array([float(v_leader)]), F[None], rate[None], goal[None], times)[0]

    def targets(self, v_leader: float) -> fm.Targets:
        """The followers' virtual targets now (eq. (2)-(4))."""
        F, rate, accel, _ = self.formation_state()
        return fm.virtual_targets(self.buffer, v_leader, F, rate, accel)


@kernel
def _waypoint_law(waypoints, n_waypoints, waypoint, pose, v_prev, threshold, reconfiguring, done,
                  K_d, K_l, K_o, K_x, K_RT, K_theta, eps, e_theta_max, v_max, gamma_max, wheelbase, wp, v, gamma):
    """Each leader c at ``pose[c]`` tracking its waypoints (rows x, y, theta, v of ``waypoints[c]``, the first
    ``n_waypoints[c]`` of them): the current one ``waypoint[c]`` advanced past every waypoint within
    ``threshold[c]`` or past it (beyond the line through it across its heading, within ``_PASSED_RADIUS``:
    a leader held to wide turns may miss the threshold circle) but the last; ``done[c]`` set once it is at
    rest at a final waypoint with v = 0 (within ``_STOP_DISTANCE``, or within the threshold below
    ``_STOPPED``, or past it) outside a reconfiguration; the waypoint into ``wp[c]`` and the Lyapunov law
    towards it as a static target (SPEC 5, :func:`fleet_env.control.lyapunov.law`; clipped to v in [0,
    v_max], |gamma| <= gamma_max) into ``v[c]``, ``gamma[c]``."""
    for c in range(len(pose)):
        x, y, th = pose[c, 0], pose[c, 1], pose[c, 2]
        while True:
            j = waypoint[c]
            wx, wy, wth, wv = waypoints[c, j, 0], waypoints[c, j, 1], waypoints[c, j, 2], waypoints[c, j, 3]
            gap = math.hypot(x - wx, y - wy)
            passed = gap < _PASSED_RADIUS and math.cos(wth) * (x - wx) + math.sin(wth) * (y - wy) > 0.0
            if j < n_waypoints[c] - 1 and (gap < threshold[c] or passed):
                waypoint[c] = j + 1
            else:
                break
        if j == n_waypoints[c] - 1 and wv == 0.0 and not reconfiguring[c]:
            if gap < _STOP_DISTANCE or (gap < threshold[c] and v_prev[c] < _STOPPED) or passed:
                done[c] = True
        wp[c, 0], wp[c, 1], wp[c, 2], wp[c, 3] = wx, wy, wth, wv
        e_x, e_y, e_theta, e_RT, d = pose_errors(x, y, th, wx, wy, wth)
        c_c, _, vc = law(e_x, e_y, e_theta, e_RT, d, wv, 0.0, K_d, K_l, K_o, K_x, K_RT, K_theta, eps, e_theta_max)
        v[c] = min(max(vc, 0.0), v_max)
        gamma[c] = min(max(math.atan(wheelbase * c_c), -gamma_max), gamma_max)


@kernel
def _limited(v, gamma, v_prev, gamma_prev, v_cap, v_safe, reconfiguring, done, gamma_max, dt):
    """The leaders' (v, gamma) (K,) in place within their limits (the module docstring's point 2): v at
    most ``v_cap``, accelerating at most ``ACCEL`` and braking at most ``DECEL`` from ``v_prev``, at least
    ``CRAWL`` while reconfiguring, then at most the hard bound ``v_safe`` (braking harder only where it needs
    it); gamma within ``STEER_RATE`` of ``gamma_prev`` and +/- ``gamma_max``; 0 and 0 once ``done``."""
    for c in range(len(v)):
        vc = max(min(min(v[c], v_cap[c]), v_prev[c] + ACCEL * dt), v_prev[c] - DECEL * dt)
        if reconfiguring[c]:
            vc = max(vc, CRAWL)  # a running reconfiguration always finishes
        vc = min(vc, v_safe[c])
        g = gamma[c]
        g = min(min(max(max(g, gamma_prev[c] - STEER_RATE * dt), -gamma_max[c]), gamma_prev[c] + STEER_RATE * dt), gamma_max[c])
        v[c], gamma[c] = (0.0, 0.0) if done[c] else (vc, g)


@kernel
def _project(segments, n_segments, x, y, progress, segment):
    """:meth:`Leaders._project` in place: for each copy c, among its route segments k .. k + 2 (k =
    ``segment[c]``; rows (start x, y, direction x, y, length, length^2, cumulative length)) the one whose
    closest point to (x, y) is nearest (a later one only if nearer by more than 1e-12 m), its index and
    the arc length of that point; a copy without segments: 0."""
    R = segments.shape[1]
    for c in range(len(x)):
        if n_segments[c] == 0:
            progress[c], segment[c] = 0.0, 0
            continue
        best, pick, at = math.nan, 0, 0.0
        for j in range(3):
            k = segment[c] + j
            r = min(k, R - 1)
            ax, ay, dx, dy = segments[c, r, 0], segments[c, r, 1], segments[c, r, 2], segments[c, r, 3]
            t = min(max(((x[c] - ax) * dx + (y[c] - ay) * dy) / segments[c, r, 5], 0.0), 1.0)
            dist = math.hypot(ax + t * dx - x[c], ay + t * dy - y[c]) if k < n_segments[c] else math.nan
            if j == 0 or dist < best - 1e-12:  # (NaN: never nearer)
                best, pick, at = dist, j, segments[c, r, 6] + t * segments[c, r, 4]
        progress[c], segment[c] = at, segment[c] + pick
