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

from fleet_env._validate import non_negative, positive
from fleet_env.vehicle import VehicleParams, wrap_angle


@dataclass(frozen=True)
class LimitCycleConfig:
    """Limit-cycle avoidance parameters.

    Attributes:
        mu: convergence rate onto the cycle (SPEC 6 field).
        K_p: orientation gain [1/s].
        margin: safety margin added to the vehicle's enclosing radius R_v when inflating ellipses [m].
        sensing_range: obstacles whose inflated ellipse's bounding circle is farther than this are ignored [m].
        v_min: least speed while avoiding [m/s] (the heading control needs motion).
        release_steps: avoidance ends after this many consecutive steps without the obstacle hindering.
    """

    mu: float = 1.0
    K_p: float = 3.0
    margin: float = 0.3
    sensing_range: float = 10.0
    v_min: float = 0.5
    release_steps: int = 5

    def __post_init__(self) -> None:
        for name in ("mu", "K_p", "sensing_range", "v_min"):
            positive(f"limit_cycle.{name}", getattr(self, name))
        if not isinstance(self.release_steps, int) or isinstance(self.release_steps, bool) or self.release_steps < 1:
            raise ValueError(f"limit_cycle.release_steps must be an integer >= 1, got {self.release_steps!r}")
        non_negative("limit_cycle.margin", self.margin)


def _local(ellipse, x, y):
    cx, cy, _, _, om = ellipse
    c, s = math.cos(om), math.sin(om)
    dx, dy = x - cx, y - cy
    return c * dx + s * dy, -s * dx + c * dy


def cycle_field(xs, ys, A, B, m, mu):
    """The limit-cycle vector field in the ellipse frame (SPEC 6): returns (x_s', y_s')."""
    rho = xs**2 / A**2 + ys**2 / B**2
    return m * (A / B) * ys + mu * xs * (1.0 - rho), -m * (B / A) * xs + mu * ys * (1.0 - rho)


def rho_of(ellipse, x, y) -> float:
    """rho = x_s^2/A^2 + y_s^2/B^2 of a world point (1 on the ellipse)."""
    xs, ys = _local(ellipse, x, y)
    return xs**2 / ellipse[2] ** 2 + ys**2 / ellipse[3] ** 2


def heading_setpoint(ellipse, pose, v: float, m: int, mu: float) -> tuple[float, float]:
    """theta_c and its time derivative theta_c' for a vehicle at ``pose`` moving at speed ``v``."""
    cx, cy, A, B, om = ellipse
    xs, ys = _local(ellipse, pose[0], pose[1])
    fx, fy = cycle_field(xs, ys, A, B, m, mu)
    # velocity of the vehicle in the ellipse frame, and the field's Jacobian
    vx, vy = v * math.cos(pose[2] - om), v * math.sin(pose[2] - om)
    rho = xs**2 / A**2 + ys**2 / B**2
    drx, dry = 2 * xs / A**2, 2 * ys / B**2
    j11 = mu * (1 - rho) - mu * xs * drx
    j12 = m * A / B - mu * xs * dry
    j21 = -m * B / A - mu * ys * drx
    j22 = mu * (1 - rho) - mu * ys * dry
    dfx, dfy = j11 * vx + j12 * vy, j21 * vx + j22 * vy
    norm2 = fx * fx + fy * fy
    theta_c = math.atan2(fy, fx) + om
    dtheta_c = (fx * dfy - fy * dfx) / norm2 if norm2 > 1e-12 else 0.0
    return float(wrap_angle(theta_c)), dtheta_c


def avoidance_command(ellipse, pose, v: float, m: int, cfg: LimitCycleConfig, params: VehicleParams, gamma_max: float | None = None):
    """(v, gamma) that follow the limit cycle around ``ellipse`` (SPEC 6); v at least ``cfg.v_min``."""
    v = min(max(v, cfg.v_min), params.v_max)
    theta_c, dtheta_c = heading_setpoint(ellipse, pose, v, m, cfg.mu)
    omega = dtheta_c + cfg.K_p * float(wrap_angle(theta_c - pose[2]))
    g_max = params.gamma_max if gamma_max is None else gamma_max
    gamma = float(np.clip(math.atan(params.wheelbase * omega / v), -g_max, g_max))
    return v, gamma


def target_frame(ellipse, target_xy):
    """Rotation angle of the frame centred on the obstacle whose x-axis points at the target."""
    return math.atan2(target_xy[1] - ellipse[1], target_xy[0] - ellipse[0])


def direction(ellipse, vehicle_xy, target_xy) -> int:
    """Direction rule: +1 (clockwise) if the vehicle is at y >= 0 in the obstacle -> target frame, else -1."""
    a = target_frame(ellipse, target_xy)
    dx, dy = vehicle_xy[0] - ellipse[0], vehicle_xy[1] - ellipse[1]
    return 1 if -math.sin(a) * dx + math.cos(a) * dy >= 0 else -1


def passed(ellipse, vehicle_xy, target_xy) -> bool:
    """True once the vehicle is past the obstacle: x > 0 in the obstacle -> target frame."""
    a = target_frame(ellipse, target_xy)
    return math.cos(a) * (vehicle_xy[0] - ellipse[0]) + math.sin(a) * (vehicle_xy[1] - ellipse[1]) > 0


def segment_hits(ellipses, p0, p1) -> np.ndarray:
    """Which ellipses (M, 5) the segment p0 -> p1 intersects (or lies inside): (M,) bool.

    In each ellipse's frame scaled to the unit circle, the point of the segment closest to the centre is
    inside it. A handful of ellipses per call: one at a time on floats.
    """
    e = np.asarray(ellipses, dtype=float).reshape(-1, 5)
    (x0, y0), (x1, y1) = (float(p0[0]), float(p0[1])), (float(p1[0]), float(p1[1]))
    out = []
    for cx, cy, A, B, om in e.tolist():
        c, s = math.cos(om), math.sin(om)
        ax, ay = (c * (x0 - cx) + s * (y0 - cy)) / A, (-s * (x0 - cx) + c * (y0 - cy)) / B
        bx, by = (c * (x1 - cx) + s * (y1 - cy)) / A, (-s * (x1 - cx) + c * (y1 - cy)) / B
        dx, dy = bx - ax, by - ay
        L2 = dx * dx + dy * dy
        t = min(max(-(ax * dx + ay * dy) / L2, 0.0), 1.0) if L2 > 0 else 0.0
        qx, qy = ax + t * dx, ay + t * dy
        out.append(qx * qx + qy * qy <= 1.0)
    return np.array(out, dtype=bool)


def ellipse_distance(ellipses, p) -> np.ndarray:
    """Approximate distance [m] from point ``p`` to each ellipse's boundary (0 inside), (M,)."""
    e = np.asarray(ellipses, dtype=float).reshape(-1, 5)
    return _radial_gap(e[:, 0], e[:, 1], e[:, 2], e[:, 3], e[:, 4], p[0], p[1])


def ellipse_distance_points(ellipse, points) -> np.ndarray:
    """Approximate distance [m] from each of ``points`` (K, 2) to one ellipse's boundary (0 inside), (K,)."""
    cx, cy, A, B, om = ellipse
    return _radial_gap(cx, cy, A, B, om, points[:, 0], points[:, 1])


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


def path_direction(ellipse, points) -> int:
    """The direction rule on the path ahead: m as if the vehicle stood at the path's point closest to the
    obstacle's centre, with the path's end as the target. The vehicle then goes round on the side the path
    passes the obstacle (the paper's rule, vehicle -> target, is undecided when a follower tracking well
    meets an obstacle on its own lane: vehicle, target and obstacle are nearly aligned)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    c = np.asarray(ellipse[:2], dtype=float)
    a, b = pts[:-1], pts[1:]
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", c - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12), 0.0, 1.0)
    q = a + t[:, None] * d
    return direction(ellipse, q[int(np.argmin(np.hypot(*(q - c).T)))], pts[-1])


def polyline_hits(ellipses, points) -> np.ndarray:
    """Which ellipses (M, 5) any segment of the polyline ``points`` (P, 2) intersects: (M,) bool."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    out = segment_hits(ellipses, pts[0], pts[1]) if len(pts) > 1 else segment_hits(ellipses, pts[0], pts[0])
    for a, b in zip(pts[1:-1], pts[2:]):
        out |= segment_hits(ellipses, a, b)
    return out


class AvoidanceSelector:
    """Hierarchical action selection with memory for one vehicle (SPEC 6; module docstring).

    ``select(ellipses, ids, pose, target_xy, path=None)`` returns the ellipse to avoid and the direction
    m, or ``None`` when the target-reaching law should act. ``ids`` identify obstacles across steps
    (oracle: the obstacle index; lidar: matched by the caller); ``path`` (K, 2): the target's path ahead.
    """

    def __init__(self, cfg: LimitCycleConfig):
        self.cfg = cfg
        self.reset()

    def reset(self) -> None:
        self.active, self.m, self.clear_steps = None, 0, 0

    def select(self, ellipses: np.ndarray, ids, pose, target_xy, path=None):
        xy = (float(pose[0]), float(pose[1]))
        if len(ellipses) == 0:
            self.reset()
            return None
        # within sensing range: the ellipse's bounding circle (radius A) is (a few ellipses: plain floats)
        reach = self.cfg.sensing_range
        near = [math.hypot(cx - xy[0], cy - xy[1]) - A <= reach for cx, cy, A, _, _ in ellipses.tolist()]
        if self.active is None and not any(near):
            return None
        near = np.array(near)
        ids = list(ids)
        line = [xy, (float(target_xy[0]), float(target_xy[1]))]
        if path is not None:
            line += [(float(px), float(py)) for px, py in np.asarray(path, dtype=float).reshape(-1, 2)]
        hinders = polyline_hits(ellipses, line) & near
        if len(line) > 2:  # with the path ahead: an obstacle the vehicle is past (towards the path's end) is behind it
            hinders &= np.array([not passed(e, xy, line[-1]) for e in ellipses], dtype=bool)
        if self.active is not None and self.active in ids:
            k = ids.index(self.active)
            # released against the ellipse shrunk by _RELEASE_SCALE: a vehicle riding the cycle (rho ~ 1) is
            # itself on the full ellipse, so every line from it would "hit" it and it would orbit for ever
            inner = ellipses[k].copy()
            inner[2:4] *= _RELEASE_SCALE
            still = bool(polyline_hits(inner[None], line)[0])
            if still and len(line) > 2:  # past the obstacle: a target still crossing it is waited for, not circled
                still = not passed(ellipses[k], xy, line[-1])
            self.clear_steps = 0 if still else self.clear_steps + 1
            if self.clear_steps < self.cfg.release_steps:
                return ellipses[k], self.m
        self.reset()
        if not hinders.any():
            return None
        cand = np.flatnonzero(hinders)
        k = int(cand[np.argmin(ellipse_distance(ellipses[cand], xy))])
        self.active = ids[k]
        self.m = path_direction(ellipses[k], line) if path is not None and len(line) > 2 else direction(ellipses[k], xy, target_xy)
        return ellipses[k], self.m
