"""The leader (part of the environment, not an agent): waypoints, limits, avoidance, reconfiguration (SPEC 7).

Each step the leader

1. tracks its current waypoint as a static target with the Lyapunov law (SPEC 5; switching to the next
   waypoint within ``waypoint_threshold``), or follows a limit cycle around an obstacle that blocks the way
   (SPEC 6, oracle ellipses);
2. obeys the leader limits of Sec. V-C for the current and the requested formation: speed
   <= corrected eq. (29) and the curvature-aware bound with the SFR rates, turning radius >= eq. (30);
3. after the physics step, records its arc in the trajectory buffer (SPEC 2), advances the SFR (SPEC 3),
   and decides on reconfigurations: it asks for the narrow formation when a stretch of route that the
   nominal formation cannot pass (an obstacle within the formation's width, or a planned corridor) comes
   within ``lookahead`` metres, and for the nominal one once the rearmost target has passed it.
   A reconfiguration always runs to completion before the next starts, so each one starts from the
   formation its matrix was certified for.
"""

from __future__ import annotations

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
_WAIT_MARGIN = 2.0  # [m] the leader waits this far before a narrow zone for the narrow formation
_STOP_DISTANCE = 0.3  # [m] the route is done when the leader is this close to a final waypoint with v = 0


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
    """Leader behaviour over a :class:`Scenario`; ``buffer`` is its recorded trajectory (for the targets)."""

    def __init__(self, scenario: Scenario, gains: LyapunovGains, limit_cycle: LimitCycleConfig):
        self.sc = scenario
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
        prefill = float(max(-np.min(F[:, 0]) for F in scenario.formations.values())) + 10.0
        self._prefill = prefill
        # route length the leader covers while the nominal formation is restored (so as not to start a
        # restore that cannot finish before the next narrow zone)
        self._restore_length = 0.0
        if scenario.narrow is not None and scenario.narrow != scenario.nominal:
            E0 = float(np.linalg.norm(nominal - scenario.formations[scenario.narrow]))
            A = scenario.matrices[(scenario.narrow, scenario.nominal)]
            if E0 > scenario.sfr_tolerance:
                # |E(t)| <= exp(max a_i t) |E0| (SPEC 3): an upper bound on the time to reach the tolerance
                t_done = math.log(E0 / scenario.sfr_tolerance) / float(-np.max(np.diag(A)))
                self._restore_length = scenario.leader_speed * t_done
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        sc = self.sc
        self.buffer = fm.TrajectoryBuffer(sc.leader_start, prefill=self._prefill, keep=self._prefill)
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
        self._limits_key, self._limits = None, None
        self._want = self.wanted_formation()  # updated after every step while no SFR runs

    def _set_formation(self, F: np.ndarray) -> None:
        """The formation (N, 2) and, for the per-step float arithmetic, its rows and rate rows as lists."""
        self.formation = F
        self._rows = F.tolist()
        self._rate_rows = None if self.sfr is None else self.sfr.rate.tolist()

    @property
    def reconfiguring(self) -> bool:
        return self.sfr is not None

    @property
    def formation_rate(self) -> np.ndarray:
        return self.sfr.rate if self.sfr is not None else np.zeros_like(self.formation)

    def wanted_formation(self) -> str:
        """The narrow formation from ``lookahead`` before a zone until the rearmost target has passed it, and
        also between two zones too close together to restore the nominal formation in between."""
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

    def _must_wait(self) -> bool:
        """Hold the leader at the entrance of a narrow zone until the narrow formation has settled."""
        if self.sc.narrow is None or self._settled_narrow():
            return False
        return any(z.s_start - _WAIT_MARGIN <= self.progress <= z.s_end for z in self.zones)

    def limits(self) -> fm.LeaderLimits:
        """Eq. (29)-(30) over the current and the requested formation (cached while neither changes)."""
        want = self.sfr_target or self._want
        key = (self.formation_name, want) if self.sfr is None else None
        if key is not None and key == self._limits_key:
            return self._limits
        l_m = max(abs(l) for _, l in self._rows)
        if want != self.formation_name or self.sfr is not None:
            l_m = max(l_m, self._reach[want])
        self._limits_key, self._limits = key, limits_for_offset(l_m, self.params.v_max, self.params.r_c_min)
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
    def command(self, pose: np.ndarray) -> tuple[float, float]:
        """(v, gamma) for the leader at ``pose`` = (x, y, theta)."""
        sc, p = self.sc, self.params
        route = sc.route
        pose = pose.tolist() if isinstance(pose, np.ndarray) else [float(c) for c in pose]  # one vehicle: floats
        x, y = pose[0], pose[1]
        while self.waypoint < len(route) - 1 and math.hypot(route[self.waypoint].x - x, route[self.waypoint].y - y) < sc.waypoint_threshold:
            self.waypoint += 1
        wp = route[self.waypoint]
        last = self.waypoint == len(route) - 1
        if last and wp.v == 0.0 and math.hypot(wp.x - x, wp.y - y) < _STOP_DISTANCE:
            self.done = True  # the law has brought it to rest at its final waypoint (v_T = 0)
        if self.done:
            return 0.0, 0.0
        lim = self.limits()
        v_cap = 0.0 if self._must_wait() else min(sc.leader_speed, lim.v_max, self._turn_speed_bound(lim))
        g_max = math.atan(p.wheelbase / lim.r_c_min)
        avoid = self.selector.select(self.ellipses, self.ellipse_ids, pose, (wp.x, wp.y))
        if avoid is not None:
            ellipse, m = avoid
            v, gamma = avoidance_command(ellipse, pose, v_cap, m, self.lc, p, gamma_max=g_max)
            return min(v, v_cap), gamma
        err = tracking_errors(pose, (wp.x, wp.y, wp.theta))
        v, gamma = lyapunov_control(err, wp.v, 0.0, self.gains, p)
        return min(v, v_cap), min(max(gamma, -g_max), g_max)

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
            want = self._want = self.wanted_formation()
            if want != self.formation_name:
                A = self.sc.matrices[(self.formation_name, want)]
                self.sfr = fm.Reconfiguration(A, self.formation, self.sc.formations[want], tol=self.sc.sfr_tolerance)
                self._set_formation(self.formation)  # now with its rate
                self.sfr_target = want
                self._E0 = self.sfr.error_norm
                self.events.append({"from": self.formation_name, "to": want, "start_step": self.step_count, "end_step": None})

    def targets(self, v_leader: float) -> fm.Targets:
        """The followers' virtual targets now (eq. (2)-(4))."""
        return fm.virtual_targets(self.buffer, v_leader, self._rows, self._rate_rows)
