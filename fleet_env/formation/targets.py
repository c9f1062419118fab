"""Virtual targets of the Deformable Virtual Structure, eq. (2)-(4) (SPEC 2)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fleet_env._xp import namespace
from fleet_env.formation.trajectory import TrajectoryBuffer


class Targets(NamedTuple):
    """Set-points of the N followers' virtual targets (world frame).

    Attributes:
        pose: (N, 3) target poses (x_T, y_T, theta_T), eq. (2).
        v: (N,) target speed along theta_T [m/s], eq. (3) (with reconfiguration rates).
        omega: (N,) target yaw rate [rad/s], eq. (4).
        kappa: (N,) leader path curvature at s_L + h_i [1/m].
        velocity: (N, 2) full world-frame velocity of each target [m/s]: ``v`` along theta_T plus the
            lateral rate ``l_i'`` along the left normal.
    """

    pose: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    kappa: np.ndarray
    velocity: np.ndarray


def target_pose(x_L, y_L, theta_L, l):
    """Eq. (2) for one target (floats) or many (arrays): the leader's pose at s_L + h_i and the lateral
    offset l_i give x_Ti = x_L - l_i sin(theta_L), y_Ti = y_L + l_i cos(theta_L), theta_Ti = theta_L."""
    xp = namespace(theta_L, l)
    return x_L - l * xp.sin(theta_L), y_L + l * xp.cos(theta_L), theta_L


def target_speed(along, kappa, l):
    """Eq. (3)-(4) for a target sliding along the leader's path at ``along`` = v_L + h_i' [m/s] where the
    path has curvature ``kappa``: (v_Ti, omega_Ti) = (along (1 - l_i kappa), along kappa). Floats or arrays."""
    omega = along * kappa
    return along - l * omega, omega


def target_poses(leader_pose, formation) -> np.ndarray:
    """Eq. (2) vectorised: target poses (N, 3) from the leader's poses at s_L + h_i, (N, 3), and the
    formation (N, 2)."""
    leader_pose = np.asarray(leader_pose, dtype=float)
    l = np.asarray(formation, dtype=float)[:, 1]
    pose = np.empty_like(leader_pose)
    pose[:, 0], pose[:, 1], pose[:, 2] = target_pose(leader_pose[:, 0], leader_pose[:, 1], leader_pose[:, 2], l)
    return pose


def target_velocities(v_leader: float, kappa, formation, formation_rate=None):
    """Eq. (3)-(4) extended to a changing formation, vectorised: returns ``(v_T, omega_T)``, each (N,).

    With constant f_i: v_Ti = v_L (1 - l_i kappa), omega_Ti = v_L kappa (eq. (3)-(4), kappa the curvature
    at s_L + h_i, so omega_L(h_i) = v_L kappa). While a reconfiguration changes f_i the target slides along
    the path at v_L + h_i': v_Ti = (v_L + h_i')(1 - l_i kappa), omega_Ti = (v_L + h_i') kappa.
    """
    F = np.asarray(formation, dtype=float)
    kappa = np.asarray(kappa, dtype=float)
    along = v_leader if formation_rate is None else v_leader + np.asarray(formation_rate, dtype=float)[:, 0]
    v, omega = target_speed(along, kappa, F[:, 1])
    return v, np.broadcast_to(omega, v.shape).copy()


def virtual_targets(buffer: TrajectoryBuffer, v_leader: float, formation, formation_rate=None) -> Targets:
    """All targets for the leader's recorded trajectory, its speed ``v_leader`` [m/s], the formation
    (N, 2) and its rate f' (N, 2) (``None`` = constant formation; either may be given as lists of rows):
    eq. (2)-(4).

    One target at a time on Python floats (N is a handful; the same eq. (2)-(4) functions as the
    vectorised :func:`target_poses` / :func:`target_velocities`).
    """
    F = formation if isinstance(formation, list) else np.asarray(formation, dtype=float).tolist()
    if formation_rate is None:
        rates = [(0.0, 0.0)] * len(F)
    else:
        rates = formation_rate if isinstance(formation_rate, list) else np.asarray(formation_rate, dtype=float).tolist()
    rows = []
    for (h, l), (h_dot, l_dot) in zip(F, rates):
        x_L, y_L, th_L, kappa = buffer.pose_at_offset(h)
        x, y, th = target_pose(x_L, y_L, th_L, l)
        v, omega = target_speed(v_leader + h_dot, kappa, l)
        c, s = math.cos(th), math.sin(th)
        rows.append((x, y, th, v, omega, kappa, v * c - l_dot * s, v * s + l_dot * c))
    out = np.array(rows).reshape(len(F), 8)
    return Targets(pose=out[:, 0:3], v=out[:, 3], omega=out[:, 4], kappa=out[:, 5], velocity=out[:, 6:8])
