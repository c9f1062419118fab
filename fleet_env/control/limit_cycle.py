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

import math
from dataclasses import dataclass

import numpy as np

from fleet_env._jit import flat_args, kernel
from fleet_env._validate import check_declared, declared, documented
from fleet_env.vehicle import VehicleParams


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


@kernel
def cycle_field(xs, ys, A, B, m, mu):
    """The limit-cycle vector field in the ellipse frame (SPEC 6): returns (x_s', y_s') (floats or arrays)."""
    rho = xs**2 / A**2 + ys**2 / B**2
    return m * (A / B) * ys + mu * xs * (1.0 - rho), -m * (B / A) * xs + mu * ys * (1.0 - rho)


def rho_of(ellipse, x, y):
    """rho = x_s^2/A^2 + y_s^2/B^2 of world points (1 on the ellipse; ellipses (..., 5) and points broadcast)."""
    shape, (e, x, y) = flat_args((ellipse, x, y), (1, 0, 0))
    out = np.empty(len(e))
    _rho_all(e, x, y, out)
    return out.reshape(shape)[()] if shape == () else out.reshape(shape)


def heading_setpoint(ellipse, pose, v, m, mu: float):
    """theta_c and its time derivative theta_c' for vehicles at ``pose`` (..., 3) moving at speed ``v``
    around ``ellipse`` (..., 5) in direction ``m`` (arrays broadcast; :func:`_setpoint`)."""
    shape, (e, pose, v, m) = flat_args((ellipse, pose, v, m), (1, 1, 0, 0))
    out = np.empty((2, len(v)))
    _setpoints_all(e, pose, v, m, float(mu), out)
    return out[0].reshape(shape), out[1].reshape(shape)


def avoidance_command(ellipse, pose, v, m, cfg: LimitCycleConfig, params: VehicleParams, gamma_max=None):
    """(v, gamma) that follow the limit cycle around ``ellipse`` (..., 5) (SPEC 6) for vehicles at ``pose``
    (..., 3) wanting speed ``v``, direction ``m``; v at least ``cfg.v_min`` (:func:`_cycle_command`)."""
    g_max = params.gamma_max if gamma_max is None else gamma_max
    shape, (e, pose, v, m, g_max) = flat_args((ellipse, pose, v, m, g_max), (1, 1, 0, 0, 0))
    out = np.empty((2, len(v)))
    _cycle_commands_all(e, pose, v, m, float(cfg.mu), float(cfg.K_p), float(cfg.v_min), float(params.v_max), float(params.wheelbase), g_max, out)
    return out[0].reshape(shape), out[1].reshape(shape)


@kernel
def _setpoint(cx, cy, A, B, om, x, y, theta, v, m, mu):
    """(theta_c, theta_c') of SPEC 6 for one vehicle: the field's heading at the vehicle (in the world
    frame, wrapped to [-pi, pi)) and its rate along the vehicle's motion at speed v (the field's Jacobian
    times the vehicle's velocity in the ellipse frame; 0 where the field vanishes)."""
    xs, ys = _frame(cx, cy, om, x, y)
    fx, fy = cycle_field(xs, ys, A, B, m, mu)
    vx, vy = v * math.cos(theta - om), v * math.sin(theta - om)
    rho = xs**2 / A**2 + ys**2 / B**2
    drx, dry = 2 * xs / A**2, 2 * ys / B**2
    j11 = mu * (1 - rho) - mu * xs * drx
    j12 = m * A / B - mu * xs * dry
    j21 = -m * B / A - mu * ys * drx
    j22 = mu * (1 - rho) - mu * ys * dry
    dfx, dfy = j11 * vx + j12 * vy, j21 * vx + j22 * vy
    norm2 = fx * fx + fy * fy
    theta_c = math.atan2(fy, fx) + om
    turn = fx * dfy - fy * dfx
    return (theta_c + math.pi) % (2.0 * math.pi) - math.pi, turn / norm2 if norm2 > 1e-12 else 0.0


@kernel
def _cycle_command(cx, cy, A, B, om, x, y, theta, v, m, mu, K_p, v_min, v_max, wheelbase, g_max):
    """(v, gamma) of SPEC 6 for one vehicle: v in [v_min, v_max], omega = theta_c' + K_p wrap(theta_c -
    theta), gamma = atan(l_b omega / v) within +/- g_max."""
    v = min(max(v, v_min), v_max)
    theta_c, dtheta_c = _setpoint(cx, cy, A, B, om, x, y, theta, v, m, mu)
    omega = dtheta_c + K_p * ((theta_c - theta + math.pi) % (2.0 * math.pi) - math.pi)
    return v, min(max(math.atan(wheelbase * omega / v), -g_max), g_max)


@kernel
def _setpoints_all(e, pose, v, m, mu, out):
    """:func:`_setpoint` of each row, into ``out`` (2, n)."""
    for j in range(len(v)):
        out[0, j], out[1, j] = _setpoint(e[j, 0], e[j, 1], e[j, 2], e[j, 3], e[j, 4], pose[j, 0], pose[j, 1], pose[j, 2], v[j], m[j], mu)


@kernel
def _cycle_commands_all(e, pose, v, m, mu, K_p, v_min, v_max, wheelbase, g_max, out):
    """:func:`_cycle_command` of each row, into ``out`` (2, n)."""
    for j in range(len(v)):
        out[0, j], out[1, j] = _cycle_command(e[j, 0], e[j, 1], e[j, 2], e[j, 3], e[j, 4], pose[j, 0], pose[j, 1], pose[j, 2], v[j], m[j],
                                              mu, K_p, v_min, v_max, wheelbase, g_max[j])


def direction(ellipse, vehicle_xy, target_xy):
    """Direction rule: +1 (clockwise) if the vehicle is at y >= 0 in the obstacle -> target frame, else -1
    (ellipses (..., 5), points (..., 2), broadcast; :func:`_side`)."""
    return _sides(ellipse, vehicle_xy, target_xy, 1)


def passed(ellipse, vehicle_xy, target_xy):
    """True once the vehicle is past the obstacle: x > 0 in the obstacle -> target frame (:func:`_side`)."""
    return _sides(ellipse, vehicle_xy, target_xy, 0)


def _sides(ellipse, vehicle_xy, target_xy, which: int):
    """:func:`direction` (``which`` 1) or :func:`passed` (0) of ellipses and points that broadcast."""
    shape, (e, p, t) = flat_args((ellipse, vehicle_xy, target_xy), (1, 1, 1))
    out = np.empty(len(e), dtype=np.int64 if which else np.bool_)
    _sides_all(e, p, t, which, out)
    return out.reshape(shape)


def polyline_hits(ellipses, points) -> np.ndarray:
    """Which ellipses (..., M, 5) any segment of the polylines ``points`` (..., P, 2) intersects (or lies
    inside): (..., M) bool; one point is a segment of length 0. NaN ellipses are never hit
    (:func:`_polyline_hit`)."""
    lead, (e, pts) = flat_args((ellipses, points), (2, 2))
    M = e.shape[1]
    out = np.empty((len(e), M), dtype=np.bool_)
    _polyline_hits_all(e, pts, out)
    return out.reshape(lead + (M,))


def segment_hits(ellipses, p0, p1) -> np.ndarray:
    """Which ellipses (M, 5) the segment p0 -> p1 intersects (or lies inside): (M,) bool."""
    return polyline_hits(np.asarray(ellipses, dtype=float).reshape(-1, 5), np.array([p0, p1], dtype=float))


def ellipse_distance(ellipses, p) -> np.ndarray:
    """Approximate distance [m] from points ``p`` (..., 2) to each ellipse's boundary (0 inside), (..., M)
    for ellipses (..., M, 5): along the ray from the centre (an upper bound on the true distance;
    :func:`_gap`)."""
    shape, (e, p) = flat_args((ellipses, np.asarray(p, dtype=float)[..., None, :]), (1, 1))
    out = np.empty(len(e))
    _gaps_all(e, p, out)
    return out.reshape(shape)


_RELEASE_SCALE = 0.85  # the ellipse (semi-axes) the release test uses: hysteresis in space


def path_direction(ellipse, points):
    """The direction rule on the path ahead: m as if the vehicle stood at the path's point closest to the
    obstacle's centre, with the path's end as the target (ellipses (n, 5), paths (n, P, 2)). The vehicle
    then goes round on the side the path passes the obstacle (the paper's rule, vehicle -> target, is
    undecided when a follower tracking well meets an obstacle on its own lane: vehicle, target and
    obstacle are nearly aligned): +1 where :func:`path_offset` >= 0, else -1 (:func:`_path_m`)."""
    return np.where(path_offset(ellipse, points) >= 0, 1, -1)


def path_offset(ellipse, points):
    """Where the path passes each obstacle (n,) [m]: its point closest to the obstacle's centre, across the
    line from the centre to the path's end (> 0: on the left, seen from the centre towards the end; the
    side :func:`path_direction` goes round on) (ellipses (n, 5), paths (n, P, 2), P >= 2)."""
    e, pts = np.asarray(ellipse, dtype=float).reshape(-1, 5), np.asarray(points, dtype=float)
    if pts.ndim < 2 or pts.shape[-2] < 2:
        raise ValueError(f"path_offset needs paths of at least 2 points, got shape {pts.shape}")
    pts = np.ascontiguousarray(np.broadcast_to(pts, (len(e),) + pts.shape[-2:]))
    out = np.empty(len(e))
    _path_offsets_all(np.ascontiguousarray(e), pts, out)
    return out


# ---------------------------------------------------------------------- the geometry, per element
@kernel
def _frame(cx, cy, om, x, y):
    """The point (x, y) in the frame of the ellipse centred at (cx, cy) with orientation om: (x_s, y_s)."""
    c, s = math.cos(om), math.sin(om)
    dx, dy = x - cx, y - cy
    return c * dx + s * dy, -s * dx + c * dy


@kernel
def _rho_all(e, x, y, out):
    """rho = x_s^2/A^2 + y_s^2/B^2 (SPEC 6) of each point in its ellipse's frame, into ``out``."""
    for j in range(len(x)):
        xs, ys = _frame(e[j, 0], e[j, 1], e[j, 4], x[j], y[j])
        out[j] = xs**2 / e[j, 2] ** 2 + ys**2 / e[j, 3] ** 2


@kernel
def _m(cx, cy, px, py, tx, ty):
    """The direction rule (SPEC 6): +1 (clockwise) where (px, py) is at y >= 0 in the obstacle -> target
    frame, else -1."""
    return 1 if _side(cx, cy, px, py, tx, ty)[1] >= 0 else -1


@kernel
def _side(cx, cy, px, py, tx, ty):
    """(along, across): the point (px, py) in the frame centred on the obstacle (cx, cy) whose x axis
    points at the target (tx, ty)."""
    a = math.atan2(ty - cy, tx - cx)
    sn, cs = math.sin(a), math.cos(a)
    return cs * (px - cx) + sn * (py - cy), -sn * (px - cx) + cs * (py - cy)


@kernel
def _segment_hit(cx, cy, A, B, om, x0, y0, x1, y1):
    """The segment (x0, y0) -> (x1, y1) meets the ellipse or lies inside it: in the ellipse's frame scaled to
    the unit circle, its point closest to the centre is inside (False for a NaN ellipse)."""
    ax, ay = _frame(cx, cy, om, x0, y0)
    bx, by = _frame(cx, cy, om, x1, y1)
    ax, ay, bx, by = ax / A, ay / B, bx / A, by / B
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = min(max(-(ax * dx + ay * dy) / L2, 0.0), 1.0) if L2 > 0 else 0.0
    qx, qy = ax + t * dx, ay + t * dy
    return qx * qx + qy * qy <= 1.0


@kernel
def _polyline_hit(cx, cy, A, B, om, pts):
    """Any segment of the polyline ``pts`` (P, 2) meets the ellipse (one point: a segment of length 0)."""
    if pts.shape[0] == 1:
        return _segment_hit(cx, cy, A, B, om, pts[0, 0], pts[0, 1], pts[0, 0], pts[0, 1])
    for j in range(pts.shape[0] - 1):
        if _segment_hit(cx, cy, A, B, om, pts[j, 0], pts[j, 1], pts[j + 1, 0], pts[j + 1, 1]):
            return True
    return False


@kernel
def _gap(cx, cy, A, B, om, px, py):
    """The distance from (px, py) to the ellipse's boundary along the ray from its centre (0 inside)."""
    xs, ys = _frame(cx, cy, om, px, py)
    r = math.hypot(xs, ys)
    rho = math.sqrt(xs**2 / A**2 + ys**2 / B**2)
    boundary = r / rho if rho > 0 else 0.0  # the ellipse's radius along the ray to p (0 where rho is 0 or NaN)
    return max(r - boundary, 0.0)


@kernel
def _path_offset(cx, cy, pts):
    """:func:`path_offset` for one ellipse centre and one path (P >= 2 points)."""
    best, qx, qy = math.inf, 0.0, 0.0
    for j in range(pts.shape[0] - 1):
        ax, ay = pts[j, 0], pts[j, 1]
        dx, dy = pts[j + 1, 0] - ax, pts[j + 1, 1] - ay
        t = min(max(((cx - ax) * dx + (cy - ay) * dy) / max(dx * dx + dy * dy, 1e-12), 0.0), 1.0)
        x, y = ax + t * dx, ay + t * dy
        d = math.hypot(x - cx, y - cy)
        if j == 0 or (best == best and (d < best or d != d)):  # (numpy's argmin: the first minimum, or the first NaN)
            best, qx, qy = d, x, y
    last = pts.shape[0] - 1
    return _side(cx, cy, qx, qy, pts[last, 0], pts[last, 1])[1]


@kernel
def _path_m(cx, cy, pts):
    """:func:`path_direction` for one ellipse centre and one path (P >= 2 points): :func:`_m`'s rule on
    :func:`_path_offset`."""
    return 1 if _path_offset(cx, cy, pts) >= 0 else -1


@kernel
def _sides_all(e, p, t, which, out):
    """:func:`_m` (``which`` 1) or past the obstacle (along > 0, ``which`` 0) for each row, into ``out``."""
    for j in range(len(e)):
        if which:
            out[j] = _m(e[j, 0], e[j, 1], p[j, 0], p[j, 1], t[j, 0], t[j, 1])
        else:
            out[j] = _side(e[j, 0], e[j, 1], p[j, 0], p[j, 1], t[j, 0], t[j, 1])[0] > 0


@kernel
def _polyline_hits_all(e, pts, out):
    """:func:`_polyline_hit` of each ellipse e[b, k] and polyline pts[b], into ``out`` (B, M)."""
    for b in range(e.shape[0]):
        for k in range(e.shape[1]):
            out[b, k] = _polyline_hit(e[b, k, 0], e[b, k, 1], e[b, k, 2], e[b, k, 3], e[b, k, 4], pts[b])


@kernel
def _gaps_all(e, p, out):
    """:func:`_gap` of each row, into ``out``."""
    for j in range(len(e)):
        out[j] = _gap(e[j, 0], e[j, 1], e[j, 2], e[j, 3], e[j, 4], p[j, 0], p[j, 1])


@kernel
def _path_offsets_all(e, pts, out):
    """:func:`_path_offset` of each ellipse and path, into ``out``."""
    for j in range(len(e)):
        out[j] = _path_offset(e[j, 0], e[j, 1], pts[j])


class AvoidanceSelector:
    """Hierarchical action selection with memory for ``n`` vehicles at once (SPEC 6; module docstring).

    ``select(ellipses, pose, target_xy, path=None, ids=None, rows=None)``, with ellipses (n, M, 5) (NaN rows: none),
    poses (n, 3), targets (n, 2) and the targets' paths ahead (n, P, 2), returns ``(avoid, ellipse, m)``:
    which vehicles follow a limit cycle (n,) bool, around which ellipse (n, 5) and in which direction (n,)
    (the target-reaching law acts for the others). ``ids`` (n, M) identify obstacles across steps (oracle:
    the obstacle index, the default; lidar: matched by the caller). State: ``active`` (the id avoided,
    -1: none), ``m``, ``clear_steps``, (n,) each; ``rows`` picks the vehicles a call is for (the others'
    state stays as it is). ``started`` (n,): whether the vehicle's last call started an avoidance (round
    a new obstacle, or the same one again after its release test), whose ``m`` a caller may then set.
    """

    def __init__(self, cfg: LimitCycleConfig, n: int = 1):
        self.cfg, self.n = cfg, int(n)
        self.active, self.m, self.clear_steps = np.full(self.n, -1), np.zeros(self.n, dtype=int), np.zeros(self.n, dtype=int)
        self.started = np.zeros(self.n, dtype=bool)

    def reset(self, rows=None) -> None:
        """Forget the obstacle being avoided (of the vehicles ``rows``; default all)."""
        sel = slice(None) if rows is None else rows
        self.active[sel], self.m[sel], self.clear_steps[sel], self.started[sel] = -1, 0, 0, False

    def select(self, ellipses, pose, target_xy, path=None, ids=None, rows=None):
        """See the class docstring; ``rows``: which of the n vehicles these are (default all, in order;
        distinct)."""
        rows = np.arange(self.n) if rows is None else np.asarray(rows, dtype=int).reshape(-1)
        pose, target = np.asarray(pose, dtype=float), np.asarray(target_xy, dtype=float)
        n = len(rows)
        e = np.asarray(ellipses, dtype=float)
        e = e if e.ndim == 3 else e.reshape(n, -1, 5)
        M = e.shape[1]
        if M == 0:  # no obstacle anywhere
            self.reset(rows)
            return np.zeros(n, dtype=bool), np.full((n, 5), np.nan), np.zeros(n, dtype=int)
        parts = [pose[:, None, :2], target[:, None]] + ([np.asarray(path, dtype=float)] if path is not None and np.shape(path)[1] else [])
        line = np.ascontiguousarray(np.concatenate(parts, axis=1))
        ids = np.broadcast_to(np.arange(M) if ids is None else np.asarray(ids), (n, M))
        avoid, around = np.empty(n, dtype=np.bool_), np.empty((n, 5))
        _select(np.ascontiguousarray(e), np.ascontiguousarray(ids, dtype=np.int64), line, len(parts) == 3, float(self.cfg.sensing_range),
                int(self.cfg.release_steps), _RELEASE_SCALE, np.ascontiguousarray(rows, dtype=np.int64), self.active, self.m, self.clear_steps,
                self.started, avoid, around)
        return avoid, around, self.m[rows].copy()


@kernel
def _select(e, ids, line, has_path, sensing_range, release_steps, release_scale, rows, active, m, clear_steps, started, avoid, around):
    """:meth:`AvoidanceSelector.select` for vehicles ``rows`` (their state ``active``, ``m``, ``clear_steps``,
    ``started`` updated in place), with ellipses ``e`` (n, M, 5) (NaN rows: none), their ids (n, M) and each vehicle's
    polyline ``line`` (n, L, 2): its position, its target, then (``has_path``) the target's path ahead.

    A vehicle with no ellipse forgets; one with no ellipse within ``sensing_range`` that avoids none is left
    as it is. Otherwise an ellipse near it hinders when the polyline meets it (and, with a path, the vehicle
    is not past it towards the path's end). The one being avoided (id ``active``) is kept until the
    polyline has cleared it, shrunk to ``release_scale`` (and, with a path, while the vehicle is not past
    it), for ``release_steps`` consecutive steps; else avoidance starts round the nearest hindering one
    (:func:`_gap`), in the direction of :func:`_path_m` (with a path) or the vehicle -> target rule."""
    n, M, L = e.shape[0], e.shape[1], line.shape[1]
    for r in range(n):
        v = rows[r]
        x, y, tx, ty = line[r, 0, 0], line[r, 0, 1], line[r, L - 1, 0], line[r, L - 1, 1]
        avoid[r], started[v] = False, False
        for j in range(5):
            around[r, j] = math.nan
        any_valid, any_near = False, False
        for k in range(M):
            if e[r, k, 0] == e[r, k, 0]:
                any_valid = True
                any_near = any_near or math.hypot(e[r, k, 0] - x, e[r, k, 1] - y) - e[r, k, 2] <= sensing_range
        if not any_valid:
            active[v], m[v], clear_steps[v] = -1, 0, 0
            continue
        if not (active[v] >= 0 or any_near):
            continue
        hinders, pick, best = False, 0, math.inf
        found, held = False, 0
        for k in range(M):
            cx, cy, A, B, om = e[r, k, 0], e[r, k, 1], e[r, k, 2], e[r, k, 3], e[r, k, 4]
            if cx != cx:
                continue
            if not found and active[v] >= 0 and ids[r, k] == active[v]:
                found, held = True, k
            if math.hypot(cx - x, cy - y) - A > sensing_range or not _polyline_hit(cx, cy, A, B, om, line[r]):
                continue
            if has_path and _side(cx, cy, x, y, tx, ty)[0] > 0:  # past it: behind the vehicle
                continue
            hinders = True
            g = _gap(cx, cy, A, B, om, x, y)
            if g < best:
                best, pick = g, k
        cx, cy, A, B, om = e[r, held, 0], e[r, held, 1], e[r, held, 2], e[r, held, 3], e[r, held, 4]
        still = _polyline_hit(cx, cy, A * release_scale, B * release_scale, om, line[r])
        if has_path:  # past the obstacle: a target still crossing it is waited for, not circled
            still = still and not _side(cx, cy, x, y, tx, ty)[0] > 0
        clear = 0 if still else clear_steps[v] + 1
        keep = found and clear < release_steps
        start = not keep and hinders
        chosen = held if keep else pick
        for j in range(5):
            around[r, j] = e[r, chosen, j]
        if keep:
            clear_steps[v] = clear
        else:
            if start:
                active[v], started[v] = ids[r, pick], True
                m[v] = _path_m(e[r, pick, 0], e[r, pick, 1], line[r]) if has_path else _m(e[r, pick, 0], e[r, pick, 1], x, y, tx, ty)
            else:
                active[v], m[v] = -1, 0
            clear_steps[v] = 0
        avoid[r] = keep or start
