"""Obstacle avoidance with elliptic limit cycles (Sec. III-B/C, refs. [53], [54], [58]; SPEC 6).

In the frame of an (inflated) ellipse (centre, semi-axes A >= B, orientation Omega), with
rho = x_s^2 / A^2 + y_s^2 / B^2, the limit cycle is::

    x_s' =  m (A/B) y_s + mu x_s (1 - rho)
    y_s' = -m (B/A) x_s + mu y_s (1 - rho)

The ellipse is the stable orbit: d rho / dt = 2 mu rho (1 - rho). The vehicle follows the set-point heading
theta_c = atan2(y_s', x_s') + Omega with omega = theta_c' + K_p wrap(theta_c - theta), and
gamma = atan(l_b omega / v).

Direction rule: in the frame centred on the obstacle whose x-axis points at the target, m = +1 (clockwise)
when the vehicle is at y >= 0, else -1; m is kept while the same obstacle is avoided.

Hierarchical action selection (:class:`AvoidanceSelector`), anticipatory (SPEC 6, "verified since"): an
obstacle within sensing range hinders the vehicle when it intersects the polyline vehicle -> target ->
the target's path ahead (the previewed points; without them, the segment vehicle -> target of the paper's
rule). Avoidance starts when one does, and is released once the polyline has cleared the ellipse shrunk
to 85 % for ``release_steps`` consecutive steps (hysteresis in space and time: no toggling; the vehicle
riding the cycle sits on the full ellipse itself), whether or not the vehicle is "past" it, so a follower
never keeps orbiting an obstacle its target has left behind; otherwise the target-reaching law acts. The
direction m is the paper's rule applied on the path ahead (:func:`path_direction`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleet_env._validate import check_declared, declared, documented
from fleet_env.vehicle import VehicleParams, wrap_angle


@documented
@dataclass(frozen=True)
class LimitCycleConfig:
    """Limit-cycle avoidance parameters.

    Attributes:
        mu: convergence rate onto the cycle (SPEC 6 field) [1/s].
        K_p: orientation gain [1/s].
        margin: safety margin added to the vehicle's enclosing radius R_v when inflating ellipses [m].
        sensing_range: obstacles whose inflated ellipse's bounding circle is farther than this are ignored [m].
        v_min: least speed while avoiding [m/s] (the heading control needs motion).
        release_steps: avoidance ends after this many consecutive steps without the obstacle hindering.
    """

    mu: float = declared(1.0, float, 1e-3, 100.0, unit="1/s")
    K_p: float = declared(3.0, float, 1e-3, 100.0, unit="1/s")
    margin: float = declared(0.3, float, 0.0, 10.0, unit="m")
    sensing_range: float = declared(10.0, float, 1e-3, 1e3, unit="m")
    v_min: float = declared(0.5, float, 0.01, 10.0, unit="m/s")
    release_steps: int = declared(5, int, 1, 10**4, unit="steps")

    def __post_init__(self) -> None:
        check_declared(self, "limit_cycle")


def _split(ellipse):
    """The columns (cx, cy, A, B, Omega) of ellipses (..., 5)."""
    e = np.asarray(ellipse, dtype=float)
    return e[..., 0], e[..., 1], e[..., 2], e[..., 3], e[..., 4]


def _local(ellipse, x, y):
    cx, cy, _, _, om = _split(ellipse)
    c, s = np.cos(om), np.sin(om)
    dx, dy = x - cx, y - cy
    return c * dx + s * dy, -s * dx + c * dy


def cycle_field(xs, ys, A, B, m, mu):
    """The limit-cycle vector field in the ellipse frame (SPEC 6): returns (x_s', y_s')."""
    rho = xs**2 / A**2 + ys**2 / B**2
    return m * (A / B) * ys + mu * xs * (1.0 - rho), -m * (B / A) * xs + mu * ys * (1.0 - rho)


def rho_of(ellipse, x, y):
    """rho = x_s^2/A^2 + y_s^2/B^2 of a world point (1 on the ellipse)."""
    xs, ys = _local(ellipse, x, y)
    _, _, A, B, _ = _split(ellipse)
    return xs**2 / A**2 + ys**2 / B**2


def heading_setpoint(ellipse, pose, v, m, mu: float):
    """theta_c and its time derivative theta_c' for vehicles at ``pose`` (..., 3) moving at speed ``v``
    around ``ellipse`` (..., 5) in direction ``m`` (arrays broadcast)."""
    _, _, A, B, om = _split(ellipse)
    pose = np.asarray(pose, dtype=float)
    xs, ys = _local(ellipse, pose[..., 0], pose[..., 1])
    fx, fy = cycle_field(xs, ys, A, B, m, mu)
    # velocity of the vehicle in the ellipse frame, and the field's Jacobian
    vx, vy = v * np.cos(pose[..., 2] - om), v * np.sin(pose[..., 2] - om)
    rho = xs**2 / A**2 + ys**2 / B**2
    drx, dry = 2 * xs / A**2, 2 * ys / B**2
    j11 = mu * (1 - rho) - mu * xs * drx
    j12 = m * A / B - mu * xs * dry
    j21 = -m * B / A - mu * ys * drx
    j22 = mu * (1 - rho) - mu * ys * dry
    dfx, dfy = j11 * vx + j12 * vy, j21 * vx + j22 * vy
    norm2 = fx * fx + fy * fy
    theta_c = np.arctan2(fy, fx) + om
    turn = fx * dfy - fy * dfx
    dtheta_c = np.divide(turn, norm2, out=np.zeros(np.shape(turn)), where=norm2 > 1e-12)
    return wrap_angle(theta_c), dtheta_c


def avoidance_command(ellipse, pose, v, m, cfg: LimitCycleConfig, params: VehicleParams, gamma_max=None):
    """(v, gamma) that follow the limit cycle around ``ellipse`` (..., 5) (SPEC 6) for vehicles at ``pose``
    (..., 3) wanting speed ``v``, direction ``m``; v at least ``cfg.v_min``."""
    v = np.minimum(np.maximum(np.asarray(v, dtype=float), cfg.v_min), params.v_max)
    theta_c, dtheta_c = heading_setpoint(ellipse, pose, v, m, cfg.mu)
    omega = dtheta_c + cfg.K_p * wrap_angle(theta_c - np.asarray(pose, dtype=float)[..., 2])
    g_max = params.gamma_max if gamma_max is None else gamma_max
    gamma = np.minimum(np.maximum(np.arctan(params.wheelbase * omega / v), -g_max), g_max)
    return v, gamma


def _bearing(ellipse, target_xy):
    """sin and cos of the frame centred on the obstacle whose x-axis points at the target."""
    cx, cy, _, _, _ = _split(ellipse)
    t = np.asarray(target_xy, dtype=float)
    a = np.arctan2(t[..., 1] - cy, t[..., 0] - cx)
    return np.sin(a), np.cos(a)


def direction(ellipse, vehicle_xy, target_xy):
    """Direction rule: +1 (clockwise) if the vehicle is at y >= 0 in the obstacle -> target frame, else -1."""
    cx, cy, _, _, _ = _split(ellipse)
    s, c = _bearing(ellipse, target_xy)
    p = np.asarray(vehicle_xy, dtype=float)
    return np.where(-s * (p[..., 0] - cx) + c * (p[..., 1] - cy) >= 0, 1, -1)


def passed(ellipse, vehicle_xy, target_xy):
    """True once the vehicle is past the obstacle: x > 0 in the obstacle -> target frame."""
    cx, cy, _, _, _ = _split(ellipse)
    s, c = _bearing(ellipse, target_xy)
    p = np.asarray(vehicle_xy, dtype=float)
    return c * (p[..., 0] - cx) + s * (p[..., 1] - cy) > 0


def polyline_hits(ellipses, points) -> np.ndarray:
    """Which ellipses (..., M, 5) any segment of the polylines ``points`` (..., P, 2) intersects (or lies
    inside): (..., M) bool; one point is a segment of length 0. NaN ellipses are never hit.

    In each ellipse's frame scaled to the unit circle, the point of the segment closest to the centre is
    inside it.
    """
    cx, cy, A, B, om = (a[..., :, None] for a in _split(ellipses))  # (..., M, 1)
    pts = np.asarray(points, dtype=float)
    a, b = (pts[..., :-1, :], pts[..., 1:, :]) if pts.shape[-2] > 1 else (pts, pts)
    x0, y0, x1, y1 = (q[..., None, :] for q in (a[..., 0], a[..., 1], b[..., 0], b[..., 1]))  # (..., 1, S)
    c, s = np.cos(om), np.sin(om)
    ax, ay = (c * (x0 - cx) + s * (y0 - cy)) / A, (-s * (x0 - cx) + c * (y0 - cy)) / B
    bx, by = (c * (x1 - cx) + s * (y1 - cy)) / A, (-s * (x1 - cx) + c * (y1 - cy)) / B
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = np.minimum(np.maximum(np.divide(-(ax * dx + ay * dy), L2, out=np.zeros(L2.shape), where=L2 > 0), 0.0), 1.0)
    qx, qy = ax + t * dx, ay + t * dy
    return (qx * qx + qy * qy <= 1.0).any(axis=-1)


def segment_hits(ellipses, p0, p1) -> np.ndarray:
    """Which ellipses (M, 5) the segment p0 -> p1 intersects (or lies inside): (M,) bool."""
    return polyline_hits(np.asarray(ellipses, dtype=float).reshape(-1, 5), np.array([p0, p1], dtype=float))


def ellipse_distance(ellipses, p) -> np.ndarray:
    """Approximate distance [m] from points ``p`` (..., 2) to each ellipse's boundary (0 inside), (..., M)
    for ellipses (..., M, 5)."""
    p = np.asarray(p, dtype=float)
    cx, cy, A, B, om = _split(ellipses)
    return _radial_gap(cx, cy, A, B, om, p[..., 0, None], p[..., 1, None])


def _radial_gap(cx, cy, A, B, om, px, py):
    """Distance to the boundary along the ray from the centre (an upper bound on the true distance)."""
    c, s = np.cos(om), np.sin(om)
    dx, dy = px - cx, py - cy
    xs, ys = c * dx + s * dy, -s * dx + c * dy
    r = np.hypot(xs, ys)
    rho = np.sqrt(xs**2 / A**2 + ys**2 / B**2)
    with np.errstate(divide="ignore", invalid="ignore"):
        boundary = np.where(rho > 0, r / rho, 0.0)  # radius of the ellipse along the ray to p
    return np.maximum(r - boundary, 0.0)


_RELEASE_SCALE = 0.85  # the ellipse (semi-axes) the release test uses: hysteresis in space


def path_direction(ellipse, points):
    """The direction rule on the path ahead: m as if the vehicle stood at the path's point closest to the
    obstacle's centre, with the path's end as the target (ellipses (n, 5), paths (n, P, 2)). The vehicle
    then goes round on the side the path passes the obstacle (the paper's rule, vehicle -> target, is
    undecided when a follower tracking well meets an obstacle on its own lane: vehicle, target and
    obstacle are nearly aligned)."""
    pts = np.asarray(points, dtype=float)
    c = np.asarray(ellipse, dtype=float)[:, None, :2]
    a, b = pts[:, :-1], pts[:, 1:]
    d = b - a
    t = np.clip(((c - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-12), 0.0, 1.0)
    q = a + t[..., None] * d
    j = np.hypot(*np.moveaxis(q - c, -1, 0)).argmin(axis=1)
    return direction(ellipse, q[np.arange(len(q)), j], pts[:, -1])


class AvoidanceSelector:
    """Hierarchical action selection with memory for ``n`` vehicles at once (SPEC 6; module docstring).

    ``select(ellipses, pose, target_xy, path=None, ids=None, rows=None)``, with ellipses (n, M, 5) (NaN rows: none),
    poses (n, 3), targets (n, 2) and the targets' paths ahead (n, P, 2), returns ``(avoid, ellipse, m)``:
    which vehicles follow a limit cycle (n,) bool, around which ellipse (n, 5) and in which direction (n,)
    (the target-reaching law acts for the others). ``ids`` (n, M) identify obstacles across steps (oracle:
    the obstacle index, the default; lidar: matched by the caller). State: ``active`` (the id avoided,
    -1: none), ``m``, ``clear_steps``, (n,) each; ``rows`` picks the vehicles a call is for (the others'
    state stays as it is).
    """

    def __init__(self, cfg: LimitCycleConfig, n: int = 1):
        self.cfg, self.n = cfg, int(n)
        self.active, self.m, self.clear_steps = np.full(self.n, -1), np.zeros(self.n, dtype=int), np.zeros(self.n, dtype=int)

    def reset(self, rows=None) -> None:
        """Forget the obstacle being avoided (of the vehicles ``rows``; default all)."""
        sel = slice(None) if rows is None else rows
        self.active[sel], self.m[sel], self.clear_steps[sel] = -1, 0, 0

    def select(self, ellipses, pose, target_xy, path=None, ids=None, rows=None):
        """See the class docstring; ``rows``: which of the n vehicles these are (default all, in order)."""
        rows = np.arange(self.n) if rows is None else np.asarray(rows, dtype=int).reshape(-1)
        pose, target = np.asarray(pose, dtype=float), np.asarray(target_xy, dtype=float)
        n = len(rows)
        e = np.asarray(ellipses, dtype=float)
        e = e if e.ndim == 3 else e.reshape(n, -1, 5)
        M = e.shape[1]
        avoid, around, m = np.zeros(n, dtype=bool), np.full((n, 5), np.nan), self.m[rows].copy()
        if M == 0:  # no obstacle anywhere
            self.reset(rows)
            return avoid, around, m * 0
        valid = ~np.isnan(e[..., 0])
        # within sensing range: the ellipse's bounding circle (radius A) is
        near = valid & (np.hypot(e[..., 0] - pose[:, :1], e[..., 1] - pose[:, 1:2]) - e[..., 2] <= self.cfg.sensing_range)
        empty = ~valid.any(axis=1)
        self.reset(rows[empty])
        busy = np.flatnonzero(~empty & ((self.active[rows] >= 0) | near.any(axis=1)))  # the others: no change
        if len(busy):
            path = None if path is None or np.shape(path)[1] == 0 else np.asarray(path, dtype=float)[busy]
            ids = None if ids is None else np.asarray(ids)[busy]
            avoid[busy], around[busy] = self._select(rows[busy], e[busy], valid[busy], near[busy], pose[busy, :2], target[busy], path, ids)
        return avoid, around, self.m[rows].copy()

    def _select(self, rows, e, valid, near, xy, target, path, ids):
        """:meth:`select` for the vehicles ``rows`` that have an obstacle near or avoid one."""
        n, M = e.shape[:2]
        ids = np.broadcast_to(np.arange(M), (n, M)) if ids is None else ids
        active, clear_steps = self.active[rows], self.clear_steps[rows]
        line = np.concatenate([xy[:, None], target[:, None]] + ([path] if path is not None else []), axis=1)
        hinders = polyline_hits(e, line) & near
        if path is not None:  # an obstacle the vehicle is past (towards the path's end) is behind it
            hinders &= ~passed(e, xy[:, None], line[:, -1:])
        each = np.arange(n)
        match = (ids == active[:, None]) & valid & (active[:, None] >= 0)
        found = match.any(axis=1)
        held = e[each, match.argmax(axis=1)]
        # released against the ellipse shrunk by _RELEASE_SCALE: a vehicle riding the cycle (rho ~ 1) is
        # itself on the full ellipse, so every line from it would "hit" it and it would orbit for ever
        inner = held.copy()
        inner[:, 2:4] *= _RELEASE_SCALE
        still = polyline_hits(inner[:, None], line)[:, 0]
        if path is not None:  # past the obstacle: a target still crossing it is waited for, not circled
            still &= ~passed(held, xy, line[:, -1])
        clear = np.where(still, 0, clear_steps + 1)
        keep = found & (clear < self.cfg.release_steps)
        start = ~keep & hinders.any(axis=1)
        pick = np.where(hinders, ellipse_distance(e, xy), np.inf).argmin(axis=1)
        new = e[each, pick]
        m_new = path_direction(new, line) if path is not None else direction(new, xy, target)
        self.active[rows] = np.where(keep, active, np.where(start, ids[each, pick], -1))
        self.m[rows] = np.where(keep, self.m[rows], np.where(start, m_new, 0))
        self.clear_steps[rows] = np.where(keep, clear, 0)
        return keep | start, np.where(keep[:, None], held, new)
