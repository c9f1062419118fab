"""Virtual targets of the Deformable Virtual Structure, eq. (2)-(4) (SPEC 2)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fleet_env._jit import flat_args, kernel
from fleet_env.formation.trajectory import Trajectories, TrajectoryBuffer
from fleet_env.vehicle import wrap_angle


class Targets(NamedTuple):
    """Set-points of the N followers' virtual targets (world frame).

    Attributes:
        pose: (N, 3) target poses (x_T, y_T, theta_T), eq. (2); while the formation changes, theta_T is the
            direction the target moves in (the path's heading plus beta of :func:`lateral_motion`).
        v: (N,) target speed along theta_T [m/s], eq. (3) (with reconfiguration rates).
        omega: (N,) target yaw rate [rad/s], eq. (4) (plus beta').
        kappa: (N,) leader path curvature at s_L + h_i [1/m].
        velocity: (N, 2) full world-frame velocity of each target [m/s]: ``v`` along theta_T (the
            along-path motion and the lateral rate ``l_i'`` together).
    """

    pose: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    kappa: np.ndarray
    velocity: np.ndarray


@kernel
def target_pose(x_L, y_L, theta_L, l):
    """Eq. (2) for targets (floats or numpy arrays that broadcast): the leader's pose at s_L + h_i and the lateral
    offset l_i give x_Ti = x_L - l_i sin(theta_L), y_Ti = y_L + l_i cos(theta_L), theta_Ti = theta_L."""
    return x_L - l * np.sin(theta_L), y_L + l * np.cos(theta_L), theta_L


@kernel
def target_speed(along, kappa, l):
    """Eq. (3)-(4) for a target sliding along the leader's path at ``along`` = v_L + h_i' [m/s] where the
    path has curvature ``kappa``: (v_Ti, omega_Ti) = (along (1 - l_i kappa), along kappa) (floats or numpy
    arrays)."""
    omega = along * kappa
    return along - l * omega, omega


def lateral_motion(u, l_dot, u_dot, l_ddot):
    """SPEC 2's reconfiguration extension with the lateral rate: a target that moves at ``u`` =
    (v_L + h_i')(1 - l_i kappa) along the path and ``l_dot`` = l_i' across it heads at beta =
    atan2(l_i', u) from the path, at speed |(u, l_i')|, and beta turns at
    beta' = (u l_i'' - l_i' u') / (u^2 + l_i'^2). Returns ``(speed, beta, beta_dot)``;
    with l_i' = 0 this is (u, 0, 0), eq. (3)-(4) unchanged (each element by :func:`_lateral`)."""
    shape, args = flat_args((u, l_dot, u_dot, l_ddot))
    out = np.empty((3,) + shape)
    _lateral_all(*args, out.reshape(3, -1))
    return out[0], out[1], out[2]


@kernel
def _lateral(u, l_dot, u_dot, l_ddot):
    """:func:`lateral_motion` for one target (SPEC 2's reconfiguration extension): (|(u, l')|, atan2(l', u),
    (u l'' - l' u') / (u^2 + l'^2)), the last 0 where u = l' = 0."""
    n2 = u * u + l_dot * l_dot
    turn = u * l_ddot - l_dot * u_dot
    return math.sqrt(n2), math.atan2(l_dot, u), turn / n2 if n2 != 0.0 else 0.0


@kernel
def _lateral_all(u, l_dot, u_dot, l_ddot, out):
    """:func:`_lateral` of every element of the flat arrays into ``out`` (3, n)."""
    for j in range(len(u)):
        out[0, j], out[1, j], out[2, j] = _lateral(u[j], l_dot[j], u_dot[j], l_ddot[j])


def _motion(along, kappa, l, l_dot, h_ddot, l_ddot, dkappa_ds=0.0):
    """(v_T, omega_T, beta) of one target or many (arrays broadcast): :func:`_moving_target` of each."""
    shape, args = flat_args((along, kappa, l, l_dot, h_ddot, l_ddot, dkappa_ds))
    out = np.empty((3,) + shape)
    _moving_targets_all(*args, out.reshape(3, -1))
    return out[0], out[1], out[2]


@kernel
def _moving_target(along, kappa, l, l_dot, h_ddot, l_ddot, dkappa_ds):
    """(v_T, omega_T, beta) of a target sliding along the path at ``along`` = v_L + h_i' and across it at
    l_i' (SPEC 2's extension of eq. (3)-(4)): :func:`target_speed`'s u and omega, then :func:`_lateral`
    with u' = h_i''(1 - l_i kappa) - along (l_i' kappa + l_i along dkappa/ds) (the leader's own acceleration
    is not known here; it enters through the next step's values)."""
    u, omega_path = target_speed(along, kappa, l)
    u_dot = h_ddot * (1.0 - l * kappa) - along * (l_dot * kappa + l * along * dkappa_ds)
    v, beta, beta_dot = _lateral(u, l_dot, u_dot, l_ddot)
    return v, omega_path + beta_dot, beta


@kernel
def _moving_targets_all(along, kappa, l, l_dot, h_ddot, l_ddot, dkappa_ds, out):
    """:func:`_moving_target` of every element of the flat arrays into ``out`` (3, n)."""
    for j in range(len(along)):
        out[0, j], out[1, j], out[2, j] = _moving_target(along[j], kappa[j], l[j], l_dot[j], h_ddot[j], l_ddot[j], dkappa_ds[j])


def target_poses(leader_pose, formation, beta=None) -> np.ndarray:
    """Eq. (2) vectorised: target poses (N, 3) from the leader's poses at s_L + h_i, (N, 3), and the
    formation (N, 2); ``beta`` (N,) turns each heading by the direction of its lateral motion
    (:func:`lateral_motion`; None = 0, eq. (2) as printed)."""
    leader_pose = np.asarray(leader_pose, dtype=float)
    l = np.asarray(formation, dtype=float)[:, 1]
    pose = np.empty_like(leader_pose)
    pose[:, 0], pose[:, 1], pose[:, 2] = target_pose(leader_pose[:, 0], leader_pose[:, 1], leader_pose[:, 2], l)
    if beta is not None:
        pose[:, 2] = wrap_angle(pose[:, 2] + np.asarray(beta, dtype=float))
    return pose


def target_velocities(v_leader: float, kappa, formation, formation_rate=None, formation_accel=None, dkappa_ds=0.0):
    """Eq. (3)-(4) extended to a changing formation, vectorised: returns ``(v_T, omega_T, beta)``, each (N,).

    With constant f_i: v_Ti = v_L (1 - l_i kappa), omega_Ti = v_L kappa (eq. (3)-(4), kappa the curvature
    at s_L + h_i, so omega_L(h_i) = v_L kappa). While a reconfiguration changes f_i the target slides along
    the path at v_L + h_i' and across it at l_i': see :func:`lateral_motion` (``formation_accel`` = f''
    and ``dkappa_ds`` (N,), the path's curvature change at each target [1/m^2], feed beta'; 0 when not
    given, while :func:`virtual_targets` takes dkappa/ds from the buffer).
    """
    F = np.asarray(formation, dtype=float)
    kappa = np.broadcast_to(np.asarray(kappa, dtype=float), F[:, 0].shape)
    rate = np.zeros_like(F) if formation_rate is None else np.asarray(formation_rate, dtype=float)
    accel = np.zeros_like(F) if formation_accel is None else np.asarray(formation_accel, dtype=float)
    return _motion(v_leader + rate[:, 0], kappa, F[:, 1], rate[:, 1], accel[:, 0], accel[:, 1], np.asarray(dkappa_ds, dtype=float))


def virtual_targets(buffer: TrajectoryBuffer, v_leader: float, formation, formation_rate=None, formation_accel=None) -> Targets:
    """All targets of one leader's recorded trajectory, its speed ``v_leader`` [m/s], the formation (N, 2),
    its rate f' (N, 2) and the rate's derivative f'' (``None`` = 0): :func:`batch_targets` for one copy."""
    F = np.asarray(formation, dtype=float)[None]
    rate = None if formation_rate is None else np.asarray(formation_rate, dtype=float)[None]
    accel = None if formation_accel is None else np.asarray(formation_accel, dtype=float)[None]
    tg = batch_targets(buffer.store, np.array([buffer.copy]), np.array([float(v_leader)]), F, rate, accel)
    return Targets(*(a[0] for a in tg))


def batch_targets(store: Trajectories, copies, v_leader, formation, formation_rate=None, formation_accel=None,
                  preview=None) -> Targets | tuple[Targets, np.ndarray]:
    """Eq. (2)-(4) for k copies at once: the targets (arrays (k, N, ...)) of the records ``copies`` of
    ``store`` (None: all), the leaders' speeds (k,), the formations (k, N, 2), their rates f' and the rates'
    derivatives f'' (k, N, 2) (``None`` = 0). Heading and yaw rate include the lateral motion
    (:func:`lateral_motion`); dkappa/ds, which beta' needs while l' != 0, is the curvature's change over
    the ``_SLOPE_STEP`` metres of path just ahead of each target. With ``preview = (goal, times)`` also
    :func:`batch_preview`'s positions, from the same pass over the records: returns ``(targets, preview)``."""
    F = np.asarray(formation, dtype=float)
    moving = formation_rate is not None and np.any(formation_rate)  # a reconfiguration runs in some copy
    rate = np.zeros_like(F) if formation_rate is None else np.asarray(formation_rate, dtype=float)
    h, l_dot = F[..., 0], rate[..., 1]
    sel = slice(None) if copies is None else copies
    k, n = h.shape
    v_leader = np.asarray(v_leader, dtype=float)
    points = [store.s_head[sel][:, None] + h]
    if moving:
        ahead, sloped, at = _slope_points(points[0], h, l_dot != 0.0)
        points.append(at)
    if preview is not None:
        Ft, s_ahead = _preview_path(F, rate, preview[0], v_leader, preview[1])
        points.append(store.s_head[sel][:, None] + np.minimum(s_ahead, 0.0).reshape(k, -1))
    pose, kappa_all = store.query(np.concatenate(points, axis=1) if len(points) > 1 else points[0], copies)
    kappa = kappa_all[:, :n]
    if moving:
        accel = np.zeros_like(F) if formation_accel is None else np.asarray(formation_accel, dtype=float)
        slope = _slopes(kappa, kappa_all[:, n : 2 * n], sloped, ahead)
    else:
        accel, slope = rate, rate[..., 0]  # (unread: no lateral motion anywhere)
    out, v, omega, velocity = np.empty((k, n, 3)), np.empty((k, n)), np.empty((k, n)), np.empty((k, n, 2))
    _targets(np.ascontiguousarray(pose[:, :n]), np.ascontiguousarray(kappa), np.ascontiguousarray(slope, dtype=float), np.ascontiguousarray(F),
             np.ascontiguousarray(rate), np.ascontiguousarray(accel, dtype=float), np.ascontiguousarray(v_leader.reshape(-1)), bool(moving),
             out, v, omega, velocity)
    targets = Targets(pose=out, v=v, omega=omega, kappa=np.ascontiguousarray(kappa), velocity=velocity)
    if preview is None:
        return targets
    queried = pose[:, (2 if moving else 1) * n :].reshape(Ft.shape[:-1] + (3,))
    return targets, _preview_positions(store, sel, Ft, s_ahead, queried)


@kernel
def _targets(leader, kappa, slope, F, rate, accel, v_leader, moving, pose, v, omega, velocity):
    """:func:`batch_targets` after its trajectory query, into ``pose`` (k, N, 3), ``v``, ``omega`` (k, N)
    and ``velocity`` (k, N, 2): eq. (2) at the leader's poses ``leader`` (k, N, 3) at s_L + h_i, eq. (3)-(4)
    at ``along`` = v_L + h_i' on curvature ``kappa``, and where a reconfiguration runs (``moving``) the
    lateral motion (:func:`_moving_target`, dkappa/ds = ``slope``); without lateral motion a target moving backwards (u < 0) heads the other way."""
    k, n = kappa.shape
    for c in range(k):
        for i in range(n):
            l, kap = F[c, i, 1], kappa[c, i]
            along = v_leader[c] + rate[c, i, 0]
            pose[c, i, 0], pose[c, i, 1], th = target_pose(leader[c, i, 0], leader[c, i, 1], leader[c, i, 2], l)
            u, om = target_speed(along, kap, l)
            if moving:
                speed, om, beta = _moving_target(along, kap, l, rate[c, i, 1], accel[c, i, 0], accel[c, i, 1], slope[c, i])
                th = (th + beta + math.pi) % (2.0 * math.pi) - math.pi
            else:
                speed = abs(u)
                if u < 0.0:
                    th = (th + math.pi + math.pi) % (2.0 * math.pi) - math.pi
            pose[c, i, 2], v[c, i], omega[c, i] = th, speed, om
            velocity[c, i, 0], velocity[c, i, 1] = speed * math.cos(th), speed * math.sin(th)


def path_slopes(store: Trajectories, copies, h, sloped, ahead=()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The leader path's curvature at each target's arc length s_head + h (k, N) of the records ``copies``
    and its change per metre over the ``_SLOPE_STEP`` metres just ahead (where ``sloped``, else 0): the
    same numbers :func:`batch_targets` uses for beta'; and the curvature ``ahead`` [m] (A,) further on
    along the path each target will run on (k, N, A), no further than the leader's head (the path known)."""
    s = store.s_head[copies][:, None] + h
    step, sloped, at_step = _slope_points(s, h, sloped)
    n = h.shape[1]
    reach = np.minimum(np.asarray(ahead, dtype=float)[None, None, :], np.maximum(-h, 0.0)[..., None])  # (k, N, A)
    at = np.concatenate([s, at_step, (s[..., None] + reach).reshape(len(s), -1)], axis=1)
    _, kappa_all = store.query(at, copies)
    kappa = kappa_all[:, :n]
    slope = _slopes(kappa, kappa_all[:, n : 2 * n], sloped, step)
    return kappa, slope, kappa_all[:, 2 * n :].reshape(reach.shape)


def batch_preview(store: Trajectories, copies, v_leader, formation, formation_rate, goal, times) -> np.ndarray:
    """Where each target will be ``times`` (P,) [s] ahead, world frame (k, N, P, 2), for k copies: on the
    leader's recorded path at s_L + h_i + v_L t (beyond the leader's head: straight on along its heading),
    offset by l_i (eq. (2)), with the formation (k, N, 2) moved on by its rate (k, N, 2) but not past
    ``goal`` (k, N, 2), the one it changes to (rate 0 and goal = formation when none runs). A target with
    h_i < 0 runs on path the leader has already driven, so this is known, not guessed, up to |h_i| / v_L
    seconds ahead."""
    F, rate = np.asarray(formation, dtype=float), np.asarray(formation_rate, dtype=float)
    Ft, s = _preview_path(F, rate, goal, np.asarray(v_leader, dtype=float), times)
    k = len(F)
    sel = slice(None) if copies is None else copies
    queried, _ = store.query((store.s_head[sel][:, None] + np.minimum(s, 0.0).reshape(k, -1)), copies)
    return _preview_positions(store, sel, Ft, s, queried.reshape(Ft.shape[:-1] + (3,)))


def _preview_path(F, rate, goal, v_leader, times):
    """The formation at each preview time (k, N, P, 2) and the targets' arc lengths ahead of the head
    (k, N, P) (:func:`_preview_formations`)."""
    F = np.ascontiguousarray(F, dtype=float)
    k, n = F.shape[:2]
    t = np.ascontiguousarray(times, dtype=float).reshape(-1)
    Ft, s = np.empty((k, n, len(t), 2)), np.empty((k, n, len(t)))
    _preview_formations(F, np.ascontiguousarray(rate, dtype=float), np.ascontiguousarray(np.broadcast_to(goal, F.shape), dtype=float),
                        np.ascontiguousarray(v_leader, dtype=float).reshape(-1), t, Ft, s)
    return Ft, s


@kernel
def _preview_formations(F, rate, goal, v_leader, t, Ft, s):
    """The preview's formation (:func:`batch_preview`; finite inputs): each target's entry moved on by its
    rate for each time t_p, not past ``goal``:
    F + min(max(rate t_p, min(goal - F, 0)), max(goal - F, 0)), and its arc length ahead of the head,
    h(t_p) + v_L t_p."""
    k, n = F.shape[0], F.shape[1]
    for c in range(k):
        for i in range(n):
            for p in range(len(t)):
                for j in range(2):
                    gap = goal[c, i, j] - F[c, i, j]
                    Ft[c, i, p, j] = F[c, i, j] + min(max(rate[c, i, j] * t[p], min(gap, 0.0)), max(gap, 0.0))
                s[c, i, p] = Ft[c, i, p, 0] + v_leader[c] * t[p]


def _preview_positions(store, sel, Ft, s, queried) -> np.ndarray:
    """Eq. (2) at the previewed arc lengths: on the record where ``s`` <= 0 (``queried``), straight on from
    the head beyond it (:func:`_previewed`)."""
    out = np.empty(Ft.shape)
    _previewed(np.ascontiguousarray(store.head[sel]), np.ascontiguousarray(Ft), np.ascontiguousarray(s), np.ascontiguousarray(queried), out)
    return out


@kernel
def _previewed(head, Ft, s, queried, out):
    """:func:`_preview_positions` into ``out`` (k, N, P, 2): the path's pose at arc length s (the record's
    ``queried`` where s <= 0, else straight on from the head), offset by l (eq. (2))."""
    k, n, P = s.shape
    for c in range(k):
        for i in range(n):
            for p in range(P):
                if s[c, i, p] <= 0.0:
                    x, y, th = queried[c, i, p, 0], queried[c, i, p, 1], queried[c, i, p, 2]
                else:
                    th = head[c, 2]
                    x, y = head[c, 0] + s[c, i, p] * math.cos(th), head[c, 1] + s[c, i, p] * math.sin(th)
                out[c, i, p, 0], out[c, i, p, 1], _ = target_pose(x, y, th, Ft[c, i, p, 1])


_SLOPE_STEP = 0.5  # [m] dkappa/ds is the curvature's change over this stretch of the path ahead


def _slope_points(s, h, sloped):
    """Where dkappa/ds is taken for targets at arc lengths ``s`` (offsets ``h`` <= 0): ``_SLOPE_STEP`` ahead,
    no further than the leader's head, only where ``sloped`` and that stretch is longer than 1e-6 m. Returns
    (the stretch, where it is taken, the arc lengths to query: ``s`` elsewhere)."""
    step = np.minimum(_SLOPE_STEP, -h)
    sloped = sloped & (step > 1e-6)
    return step, sloped, np.where(sloped, s + step, s)


def _slopes(kappa, kappa_ahead, sloped, step):
    """dkappa/ds: the curvature's change over each ``step`` where ``sloped``, else 0."""
    return np.where(sloped, (kappa_ahead - kappa) / np.where(sloped, step, 1.0), 0.0)
