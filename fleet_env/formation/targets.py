"""Virtual targets of the Deformable Virtual Structure, eq. (2)-(4) (SPEC 2)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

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


def target_poses(leader_pose, formation) -> np.ndarray:
    """Eq. (2): target poses from the leader's poses at s_L + h_i, (N, 3), and the formation (N, 2).

    x_Ti = x_L(h_i) - l_i sin(theta_L(h_i)),  y_Ti = y_L(h_i) + l_i cos(theta_L(h_i)),
    theta_Ti = theta_L(h_i).
    """
    return _target_poses(np.asarray(leader_pose, dtype=float), np.asarray(formation, dtype=float)[:, 1])[0]


def _target_poses(leader_pose: np.ndarray, l: np.ndarray):
    """Eq. (2) and the unit heading (cos, sin) of every target."""
    th = leader_pose[:, 2]
    c, s = np.cos(th), np.sin(th)
    pose = np.empty_like(leader_pose)
    pose[:, 0], pose[:, 1], pose[:, 2] = leader_pose[:, 0] - l * s, leader_pose[:, 1] + l * c, th
    return pose, c, s


def target_velocities(v_leader: float, kappa, formation, formation_rate=None):
    """Eq. (3)-(4) extended to a changing formation: returns ``(v_T, omega_T)``, each (N,).

    With constant f_i: v_Ti = v_L (1 - l_i kappa), omega_Ti = v_L kappa (eq. (3)-(4), kappa the curvature
    at s_L + h_i, so omega_L(h_i) = v_L kappa). While a reconfiguration changes f_i the target slides along
    the path at v_L + h_i': v_Ti = (v_L + h_i')(1 - l_i kappa), omega_Ti = (v_L + h_i') kappa.
    """
    F = np.asarray(formation, dtype=float)
    kappa = np.asarray(kappa, dtype=float)
    along = v_leader if formation_rate is None else v_leader + np.asarray(formation_rate, dtype=float)[:, 0]
    omega = along * kappa
    v = along - F[:, 1] * omega  # = along (1 - l kappa)
    return v, omega if omega.shape == v.shape else np.broadcast_to(omega, v.shape).copy()


def virtual_targets(buffer: TrajectoryBuffer, v_leader: float, formation, formation_rate=None) -> Targets:
    """All targets for the leader's recorded trajectory, its speed ``v_leader`` [m/s], the formation
    (N, 2) and its rate f' (N, 2) (``None`` = constant formation): eq. (2)-(4)."""
    F = np.asarray(formation, dtype=float)
    leader, kappa = buffer.pose_at(F[:, 0])
    pose, c, s = _target_poses(leader, F[:, 1])
    v, omega = target_velocities(v_leader, kappa, F, formation_rate)
    velocity = np.empty((len(F), 2))
    if formation_rate is None:
        velocity[:, 0], velocity[:, 1] = v * c, v * s
    else:
        l_dot = np.asarray(formation_rate, dtype=float)[:, 1]
        velocity[:, 0], velocity[:, 1] = v * c - l_dot * s, v * s + l_dot * c
    return Targets(pose=pose, v=v, omega=omega, kappa=kappa, velocity=velocity)
