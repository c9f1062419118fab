"""The target terms of the view in each follower's frame, in one compiled kernel.

For follower i of copy c at (believed) pose (x, y, theta), a point (x_p, y_p) of its target is seen at

    ((x_p - x) + i (y_p - y)) exp(-i theta)  =  (e_x, e_y) of SPEC 5 (the Lyapunov law's errors),

its heading error is theta_T - theta (unwrapped: the terms take its sine and cosine) and, for the truth,
its distance d = |e| and cos(theta_T - theta) (the reward's tracking terms). The target's previewed points
(eq. (2) along the leader's recorded path, :mod:`fleet_env.formation.targets`) go through the same map.
"""

from __future__ import annotations

import math

import numpy as np

from fleet_env._jit import kernel


def in_frames(origin: np.ndarray, target: np.ndarray, path: np.ndarray):
    """The targets ``target`` (k, N, 3) and their previewed points ``path`` (k, N, P, 2) in the frames of
    the poses ``origin`` (k, N, 3) (SPEC 5's e_x, e_y, e_theta; the module docstring): (error (k, N) complex e_x + i e_y, heading error (k, N), path (k, N, P)
    complex, distance (k, N), cos of the heading error (k, N))."""
    k, N = origin.shape[:2]
    if origin.shape != (k, N, 3) or np.shape(target) != (k, N, 3) or np.ndim(path) != 4 or np.shape(path)[:2] != (k, N) or np.shape(path)[3] != 2:
        raise ValueError(f"in_frames needs origin and target (k, N, 3) and path (k, N, P, 2), got {origin.shape}, {np.shape(target)}, {np.shape(path)}")
    P = path.shape[2]
    error, path_rel = np.empty((k, N), dtype=complex), np.empty((k, N, P), dtype=complex)
    heading, distance, cos_heading = np.empty((k, N)), np.empty((k, N)), np.empty((k, N))
    _in_frames(np.ascontiguousarray(origin, dtype=float), np.ascontiguousarray(target, dtype=float), np.ascontiguousarray(path, dtype=float),
               error, heading, path_rel, distance, cos_heading)
    return error, heading, path_rel, distance, cos_heading


@kernel
def _in_frames(origin, target, path, error, heading, path_rel, distance, cos_heading):
    """:func:`in_frames` into its output arrays (the module docstring's map)."""
    k, N, P = path.shape[0], path.shape[1], path.shape[2]
    for c in range(k):
        for i in range(N):
            x, y, th = origin[c, i, 0], origin[c, i, 1], origin[c, i, 2]
            cs, sn = math.cos(th), math.sin(th)
            dx, dy = target[c, i, 0] - x, target[c, i, 1] - y
            ex, ey = dx * cs + dy * sn, dy * cs - dx * sn
            error[c, i] = complex(ex, ey)
            heading[c, i] = target[c, i, 2] - th
            distance[c, i] = math.hypot(ex, ey)
            cos_heading[c, i] = math.cos(heading[c, i])
            for j in range(P):
                px, py = path[c, i, j, 0] - x, path[c, i, j, 1] - y
                path_rel[c, i, j] = complex(px * cs + py * sn, py * cs - px * sn)
