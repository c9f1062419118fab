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

The SFR runs on a scaled clock (:class:`fleet_env.formation.Reconfiguration`, :class:`TimeScale`): it
starts from a standstill and changes smoothly, so the targets' velocities do not step when a reconfiguration
starts; it keeps every rate within a share of the scenario's ``max_rate`` while letting eq. (7)'s slow
tail run up to ``SIGMA_MAX`` times faster; and sigma <= v_L / max_i(-h_i') keeps every target's along-path
speed v_L + sigma h_i' >= 0 (targets never move backwards). The formation still follows its certified path in
formation coordinates: only its timing changes. While it
runs the leader keeps at least ``CRAWL`` m/s, so it always finishes; before a narrow zone the leader slows
so as to reach the zone when the narrow formation has settled (a bounded wait instead of a stop).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from fleet_env import vehicle as vm
from fleet_env import formation as fm
from fleet_env.formation.limits import limits_for_offset, speed_bound
from fleet_env.control.ellipses import inflate, scene_ellipses
from fleet_env.control.limit_cycle import AvoidanceSelector, LimitCycleConfig, avoidance_command, ellipse_distance_points
from fleet_env.control.lyapunov import LyapunovGains, lyapunov_control, tracking_errors
from fleet_env.scenarios.base import NarrowZone, Scenario

_PASS_MARGIN = 2.0  # [m] the rearmost target must clear a narrow zone by this much
_WAIT_MARGIN = 2.0  # [m] the narrow formation should have settled this far before a narrow zone
SCALE_BANDWIDTH = 1.0  # [rad/s] of the SFR time scale's filter (95 % of a change in 4.7 s)
SIGMA_MAX = 10.0  # the SFR's clock runs at most this much faster than eq. (7)'s (its slow tail)
RATE_FRACTION = 0.5  # formation rates stay within this share of the scenario's max_rate
CRAWL = 0.3  # [m/s] the leader's least speed while a reconfiguration runs or it waits for one
ACCEL, DECEL = 0.5, 1.0  # [m/s^2] the leader's comfortable acceleration and braking
STEER_RATE = 0.2  # [rad/s] the leader's comfortable steering rate
_STOP_DISTANCE = 0.3  # [m] the route is done when the leader is this close to a final waypoint with v = 0
_STOPPED = 0.05  # [m/s] ... or has come to rest within the waypoint threshold of it
_PASSED_RADIUS = 6.0  # [m] a waypoint the leader has driven past within this distance counts as reached


class TimeScale:
    """The SFR's time scale sigma (:class:`fleet_env.formation.Reconfiguration`) during one reconfiguration.

    sigma follows the goal min(SIGMA_MAX, RATE_FRACTION max_rate / max_i,c |f'_ic|) (f' = -A E at
    sigma = 1: every rate component stays within a share of the bound the matrix was designed for, while
    eq. (7)'s slow tail runs faster) through a critically damped second-order filter of bandwidth
    ``SCALE_BANDWIDTH``, from sigma = sigma' = 0: it starts without a step in the targets' velocities or
    accelerations and never changes abruptly. Hard bounds then keep every rate within the design bound,
    sigma <= max_rate / max |f'|, and every target moving forward: sigma <= v_L / max_i(-h_i')
    (v_L + sigma h_i' >= 0).
    """

    def __init__(self, max_rate: float):
        self.max_rate = float(max_rate)
        self.sigma, self.rate = 0.0, 0.0

    def step(self, dt: float, unscaled_rate: np.ndarray, v_leader: float) -> tuple[float, float]:
        """Advance by ``dt`` [s]; returns (sigma, sigma')."""
        fastest = float(np.max(np.abs(unscaled_rate)))
        goal = SIGMA_MAX if fastest == 0.0 else min(SIGMA_MAX, RATE_FRACTION * self.max_rate / fastest)
        w = SCALE_BANDWIDTH
        self.rate += (w * w * (goal - self.sigma) - 2.0 * w * self.rate) * dt
        self.sigma = max(0.0, self.sigma + self.rate * dt)
        hard = math.inf if fastest == 0.0 else self.max_rate / fastest  # the design bound itself
        back = float(np.max(-unscaled_rate[:, 0]))
        if back > 0.0:
            hard = min(hard, max(v_leader, 0.0) / back)
        if self.sigma > hard:
            self.sigma, self.rate = hard, min(self.rate, 0.0)
        return self.sigma, self.rate


@functools.lru_cache(maxsize=256)
def _schedule(a_bytes: bytes, n: int, from_bytes: bytes, to_bytes: bytes, tol: float, max_rate: float, dt: float) -> tuple[float, float]:
    A = np.frombuffer(a_bytes, dtype=float).reshape(n, n)
    F_from, F_to = (np.frombuffer(b, dtype=float).reshape(n, -1) for b in (from_bytes, to_bytes))
    sfr = fm.Reconfiguration(A, F_from, F_to, tol=tol, speed=0.0)
    scale = TimeScale(max_rate)
    settle, limit = math.inf, 0.05 * sfr.error_norm
    while not sfr.done and sfr.elapsed < 3600.0:
        sfr.set_speed(*scale.step(dt, sfr.unscaled_rate, math.inf))
        sfr.step(dt)
        if settle == math.inf and sfr.error_norm <= limit:
            settle = sfr.elapsed
    return (sfr.elapsed if sfr.done else math.inf), min(settle, sfr.elapsed)


def schedule(A, F_from, F_to, tol: float, max_rate: float, dt: float) -> tuple[float, float]:
    """(duration, settling time) [s] of a reconfiguration with matrix A from F_from to F_to under
    :class:`TimeScale` with a leader fast enough not to slow it: until |E| <= ``tol`` and until
    |E| <= 5 % of |E0| (cached)."""
    A, F_from, F_to = (np.ascontiguousarray(a, dtype=float) for a in (A, F_from, F_to))
    return _schedule(A.tobytes(), len(A), F_from.tobytes(), F_to.tobytes(), float(tol), float(max_rate), float(dt))


class Route:
    """The polyline start -> waypoints, with arc-length projection."""

    def __init__(self, start_xy, waypoints):
        pts = np.asarray([start_xy] + [(w.x, w.y) for w in waypoints], dtype=float)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
        self.points = pts[keep]
        seg = np.diff(self.points, axis=0)
        self.lengths = np.linalg.norm(seg, axis=1)
        self.cum = np.concatenate([[0.0], np.cumsum(self.lengths)])
        self.length = float(self.cum[-1])
        # plain floats for the per-step projection
        self._start = self.points[:-1].tolist()
        self._dir = seg.tolist()
        self._lens = self.lengths.tolist()
        self._len2 = (self.lengths**2).tolist()
        self._cum = self.cum.tolist()

    def project(self, xy, k_hint: int = 0) -> tuple[float, int]:
        """Arc length of the closest point on segments k_hint.. k_hint + 2 (monotone progress)."""
        if len(self.lengths) == 0:
            return 0.0, 0
        x, y = float(xy[0]), float(xy[1])
        best = (math.inf, 0.0, k_hint)
        for k in range(k_hint, min(k_hint + 3, len(self.lengths))):
            (ax, ay), (dx, dy) = self._start[k], self._dir[k]
            t = min(max(((x - ax) * dx + (y - ay) * dy) / self._len2[k], 0.0), 1.0)
            dist = math.hypot(ax + t * dx - x, ay + t * dy - y)
            if dist < best[0] - 1e-12:
                best = (dist, self._cum[k] + t * self._lens[k], k)
        return best[1], best[2]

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
    for k, e in enumerate(ellipses):
        close = np.flatnonzero(ellipse_distance_points(e, pts) < reach)
        if len(close):
            zones.append(NarrowZone(float(s[close[0]]) - float(e[2]), float(s[close[-1]]) + float(e[2]), f"obstacle {k}"))
    return zones


class Leader:
    """Leader behaviour over a :class:`Scenario`; ``buffer`` is its recorded trajectory (for the targets);
    ``deadline``: the episode's last step (None: no limit), before which every reconfiguration must end."""

    def __init__(self, scenario: Scenario, gains: LyapunovGains, limit_cycle: LimitCycleConfig, deadline: int | None = None,
                 store: fm.Trajectories | None = None, copy: int = 0):
        self.sc = scenario
        self._store, self._copy = store, copy  # where the trajectory is recorded (row ``copy`` of a batch)
        self.params = scenario.vehicle
        self.gains = gains
        self.lc = limit_cycle
        self.route = Route(scenario.leader_start[:2], scenario.route)
        margin = self.params.enclosing_radius + limit_cycle.margin
        self.ellipses = inflate(scene_ellipses(scenario.scene), margin)
        self.ellipse_ids = list(range(len(self.ellipses)))
        nominal = scenario.formations[scenario.nominal]
        reach = float(np.max(np.abs(nominal[:, 1])))
        zones = list(scenario.zones)
        if scenario.narrow is not None and scenario.narrow != scenario.nominal:
            narrow_reach = float(np.max(np.abs(scenario.formations[scenario.narrow][:, 1])))
            if reach > narrow_reach:
                zones += obstacle_zones(self.route, self.ellipses, reach)
        self.zones = sorted(zones, key=lambda z: z.s_start)
        self._reach = {name: float(np.abs(F[:, 1]).max()) for name, F in scenario.formations.items()}
        self._limits = limits_for_offset(max(self._reach.values()), self.params.v_max, self.params.r_c_min)
        prefill = float(max(-np.min(F[:, 0]) for F in scenario.formations.values())) + 10.0
        self._prefill = prefill
        # each reconfiguration's duration (until |E| <= the tolerance) and settling time (5 % of |E0|) on
        # the wall clock, with the time scale of TimeScale (a leader fast enough not to slow it)
        self._duration, self._settle = {}, {}
        for (a, b), A in scenario.matrices.items():
            F_a, F_b = scenario.formations[a], scenario.formations[b]
            self._duration[(a, b)], self._settle[(a, b)] = schedule(A, F_a, F_b, scenario.sfr_tolerance, scenario.max_rate, scenario.dt)
        # route length the leader covers while the nominal formation is restored (so as not to start a
        # restore that cannot finish before the next narrow zone)
        self._restore_length = 0.0
        if scenario.narrow is not None and scenario.narrow != scenario.nominal:
            self._restore_length = scenario.leader_speed * self._duration[(scenario.narrow, scenario.nominal)]
        self.deadline = deadline
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        sc = self.sc
        self.buffer = fm.TrajectoryBuffer(sc.leader_start, prefill=self._prefill, keep=self._prefill, store=self._store, copy=self._copy)
        self.formation_name = sc.nominal
        self.sfr: fm.Reconfiguration | None = None
        self._set_formation(sc.formations[sc.nominal].copy())
        self.sfr_target: str | None = None
        self.waypoint = 0
        self.progress = 0.0
        self._segment = 0
        self.selector = AvoidanceSelector(self.lc)
        self.events: list[dict] = []  # reconfiguration log: start/end step, from, to
        self.step_count = 0
        self.done = False
        self._bound_key, self._bound = None, math.inf

    def _set_formation(self, F: np.ndarray) -> None:
        """The formation (N, 2) and, for the per-step float arithmetic, its rows, rate and acceleration
        rows as lists."""
        self.formation = F
        self._rows = F.tolist()
        self._rate_rows = None if self.sfr is None else self.sfr.rate.tolist()
        self._accel_rows = None if self.sfr is None else self.sfr.acceleration.tolist()

    @property
    def reconfiguring(self) -> bool:
        return self.sfr is not None

    @property
    def formation_rate(self) -> np.ndarray:
        return self.sfr.rate if self.sfr is not None else np.zeros_like(self.formation)

    def wanted_formation(self) -> str:
        """The narrow formation from ``lookahead`` before a zone until the rearmost target has passed it, and
        also between two zones too close together to restore the nominal formation in between; the current
        one where a change could not finish before the route's end or the deadline."""
        want = self._wanted()
        if want != self.formation_name and not self._can_finish(self.formation_name, want):
            return self.formation_name
        return want

    def _can_finish(self, a: str, b: str) -> bool:
        t = self._duration[(a, b)]
        if self.deadline is not None and self.step_count + t / self.sc.dt > self.deadline:
            return False
        return self.route.length - self.progress >= self.sc.leader_speed * t + _STOP_DISTANCE

    def _wanted(self) -> str:
        sc = self.sc
        if sc.narrow is None:
            return sc.nominal
        rear = min(h for h, _ in self._rows)
        for z in self.zones:
            if z.s_start - sc.lookahead <= self.progress and self.progress + rear <= z.s_end + _PASS_MARGIN:
                return sc.narrow
            if self.formation_name == sc.narrow and self.progress < z.s_start <= self.progress + sc.lookahead + self._restore_length:
                return sc.narrow
        return sc.nominal

    def _settled_narrow(self) -> bool:
        """The narrow formation is in place: done, or within 5 % of its initial error (SPEC 3's settling)."""
        if self.sfr is None:
            return self.formation_name == self.sc.narrow
        return self.sfr_target == self.sc.narrow and self.sfr.error_norm <= 0.05 * self._E0

    def _zone_speed_cap(self) -> float:
        """Before a narrow zone whose narrow formation has not settled: the speed that brings the leader to
        the zone (less ``_WAIT_MARGIN``) no sooner than the settling time, at least ``CRAWL``."""
        if self.sc.narrow is None or self._settled_narrow():
            return math.inf
        for z in self.zones:
            if z.s_start - self.sc.lookahead <= self.progress <= z.s_end:
                gap = z.s_start - _WAIT_MARGIN - self.progress
                if self.sfr is None or self.sfr_target != self.sc.narrow:  # not started, or a restore still runs
                    start = self.sfr_target or self.formation_name
                    return max(CRAWL, gap / self._duration.get((start, self.sc.narrow), 1.0))
                t_left = self._settle[(self._from, self.sc.narrow)] - self.sfr.elapsed
                return max(CRAWL, gap / t_left) if t_left > 1e-3 else math.inf
        return math.inf

    def limits(self) -> fm.LeaderLimits:
        """Eq. (29)-(30) with l_m over all the scenario's formations (fixed for the episode)."""
        return self._limits

    def _turn_speed_bound(self, lim: fm.LeaderLimits) -> float:
        """The instantaneous speed bound (eq. (21) with the SFR rates) at the sharpest allowed turn, either
        way; constant (cached) while the formation does not change."""
        key = (self.formation_name, lim.l_m) if self.sfr is None else None
        if key is not None and key == self._bound_key:
            return self._bound
        rates = self._rate_rows if self._rate_rows is not None else [(0.0, 0.0)] * len(self._rows)
        bound = speed_bound([l for _, l in self._rows], rates, (lim.kappa_max, -lim.kappa_max), self.params.v_max)
        self._bound_key, self._bound = key, bound
        return self._bound

    # ------------------------------------------------------------------ control
    def _reached(self, wp, x: float, y: float) -> bool:
        """Within ``waypoint_threshold`` of the waypoint, or past it (beyond the line through it across its
        heading) within ``_PASSED_RADIUS``: a leader held to wide turns may miss the threshold circle."""
        return math.hypot(x - wp.x, y - wp.y) < self.sc.waypoint_threshold or self._passed(wp, x, y)

    @staticmethod
    def _passed(wp, x: float, y: float) -> bool:
        dx, dy = x - wp.x, y - wp.y
        return math.hypot(dx, dy) < _PASSED_RADIUS and math.cos(wp.theta) * dx + math.sin(wp.theta) * dy > 0.0

    def command(self, pose: np.ndarray, v_prev: float = 0.0, gamma_prev: float = 0.0) -> tuple[float, float]:
        """(v, gamma) for the leader at ``pose`` = (x, y, theta) that drove (v_prev, gamma_prev) last step."""
        sc, p = self.sc, self.params
        route = sc.route
        pose = pose.tolist() if isinstance(pose, np.ndarray) else [float(c) for c in pose]  # one vehicle: floats
        x, y = pose[0], pose[1]
        while self.waypoint < len(route) - 1 and self._reached(route[self.waypoint], x, y):
            self.waypoint += 1
        wp = route[self.waypoint]
        last = self.waypoint == len(route) - 1
        if last and wp.v == 0.0 and self.sfr is None:
            gap = math.hypot(wp.x - x, wp.y - y)
            if gap < _STOP_DISTANCE or (gap < sc.waypoint_threshold and v_prev < _STOPPED) or self._passed(wp, x, y):
                self.done = True  # at rest at its final waypoint (v_T = 0), or past it: it stops there
        if self.done:
            return 0.0, 0.0
        lim = self.limits()
        v_safe = min(lim.v_max, self._turn_speed_bound(lim))  # eq. (21), (29): hard bounds
        v_cap = min(sc.leader_speed, self._zone_speed_cap(), v_safe)  # with the plan's caps
        g_max = math.atan(p.wheelbase / lim.r_c_min)  # eq. (30)
        avoid, ellipse, m = self.selector.select(self.ellipses[None], np.array([pose]), np.array([[wp.x, wp.y]]))
        if avoid[0]:
            v, gamma = (float(a) for a in avoidance_command(ellipse[0], pose, v_cap, m[0], self.lc, p, gamma_max=g_max))
        else:
            err = tracking_errors(pose, (wp.x, wp.y, wp.theta))
            v, gamma = lyapunov_control(err, wp.v, 0.0, self.gains, p)
            if sc.leader_turn_radius is not None:  # wider turns keep the targets apart (the scenario's choice)
                g_max = math.atan(p.wheelbase / max(lim.r_c_min, sc.leader_turn_radius))
        dt = sc.dt
        v = max(min(v, v_cap, v_prev + ACCEL * dt), v_prev - DECEL * dt)
        if self.sfr is not None:
            v = max(v, CRAWL)  # a running reconfiguration always finishes
        v = min(v, v_safe)  # brake harder only where a hard bound needs it
        gamma = min(max(gamma, gamma_prev - STEER_RATE * dt, -g_max), gamma_prev + STEER_RATE * dt, g_max)
        return v, gamma

    def after_step(self, pose: np.ndarray, v: float, gamma: float, dt: float) -> None:
        """Record the step the leader actually made, advance the SFR, decide on reconfigurations."""
        self.step_count += 1
        self.buffer.extend(vm.curvature(float(gamma), self.params.wheelbase), float(v) * dt)
        self.progress, self._segment = self.route.project((float(pose[0]), float(pose[1])), self._segment)
        if self.sfr is not None:
            F = self.sfr.step(dt)
            if self.sfr.done:
                self.formation_name = self.sfr_target
                self.events[-1]["end_step"] = self.step_count
                self.sfr, self.sfr_target = None, None
            self._set_formation(F)
        if self.sfr is None:
            want = self.wanted_formation()
            if want != self.formation_name:
                A = self.sc.matrices[(self.formation_name, want)]
                self.sfr = fm.Reconfiguration(A, self.formation, self.sc.formations[want], tol=self.sc.sfr_tolerance, speed=0.0)
                self.sfr_target = want
                self._from = self.formation_name
                self._scale = TimeScale(self.sc.max_rate)
                self._E0 = self.sfr.error_norm
                self.events.append({"from": self.formation_name, "to": want, "start_step": self.step_count, "end_step": None})
        if self.sfr is not None:
            self.sfr.set_speed(*self._scale.step(dt, self.sfr.unscaled_rate, float(v)))
            self._set_formation(self.sfr.formation)  # with its (scaled) rate

    def formation_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(F, F', F'', the formation F changes to) (N, 2) each: zeros and F itself when none runs."""
        if self.sfr is None:
            zero = np.zeros_like(self.formation)
            return self.formation, zero, zero, self.formation
        return self.formation, self.sfr.rate, self.sfr.acceleration, self.sfr.F_to

    def preview(self, v_leader: float, times) -> np.ndarray:
        """Where each target will be ``times`` [s] ahead (world frame, (N, K, 2)):
        :func:`fleet_env.formation.batch_preview` for this leader."""
        F, rate, _, goal = self.formation_state()
        buf = self.buffer
        return fm.batch_preview(buf.store, np.array([buf.copy]), np.array([float(v_leader)]), F[None], rate[None], goal[None], times)[0]

    def targets(self, v_leader: float) -> fm.Targets:
        """The followers' virtual targets now (eq. (2)-(4))."""
        F, rate, accel, _ = self.formation_state()
        return fm.virtual_targets(self.buffer, v_leader, F, rate, accel)
