"""Enclosing ellipses of obstacles (SPEC 6): from the true shapes (oracle) or from a lidar scan.

An ellipse is a row ``(cx, cy, A, B, Omega)``: centre [m], semi-axes A >= B [m], orientation [rad].
Arrays of ellipses have shape (M, 5).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from fleet_env._jit import kernel
from fleet_env.world import Box, Circle, Polygon, Scene

_MIN_AXIS = 0.1  # [m] thinnest ellipse fitted to a scan


def _normalise(cx, cy, a, b, omega) -> tuple[float, float, float, float, float]:
    if b > a:
        a, b, omega = b, a, omega + math.pi / 2
    omega = (omega + math.pi / 2) % math.pi - math.pi / 2  # an ellipse is symmetric under omega + pi
    return float(cx), float(cy), float(a), float(b), float(omega)


def _containing(points: np.ndarray, centre: np.ndarray, axes_dir: np.ndarray, ratio: float):
    """Smallest ellipse with the given centre, axis directions and B/A ratio containing ``points``."""
    local = (points - centre) @ axes_dir  # columns: along the major, the minor axis
    rho = np.max(local[:, 0] ** 2 + (local[:, 1] / ratio) ** 2)
    a = math.sqrt(rho)
    return a, a * ratio


def fit_ellipse(points, min_axis: float = _MIN_AXIS) -> tuple[float, float, float, float, float]:
    """PCA ellipse of 2-D ``points`` (K, 2), scaled to contain every point (SPEC 6's lidar substitute)."""
    pts = np.asarray(points, dtype=float)
    centre = pts.mean(axis=0)
    if len(pts) == 1:
        return _normalise(centre[0], centre[1], min_axis, min_axis, 0.0)
    cov = np.cov((pts - centre).T) + 1e-12 * np.eye(2)
    w, vecs = np.linalg.eigh(cov)  # ascending
    major, minor = vecs[:, 1], vecs[:, 0]
    ratio = math.sqrt(max(w[0], 0.0) / w[1]) if w[1] > 0 else 1.0
    ratio = min(max(ratio, 0.05), 1.0)
    a, b = _containing(pts, centre, np.column_stack([major, minor]), ratio)
    a, b = max(a, min_axis), max(b, min_axis)
    return _normalise(centre[0], centre[1], a, b, math.atan2(major[1], major[0]))


def obstacle_ellipse(obstacle) -> tuple[float, float, float, float, float]:
    """Enclosing ellipse of a scene obstacle (oracle): a w x h box -> semi-axes w/sqrt(2), h/sqrt(2);
    a circle -> itself; a convex polygon -> the PCA ellipse of its vertices scaled to contain them."""
    if isinstance(obstacle, Box):
        w, h = obstacle.size
        return _normalise(*obstacle.center, w / math.sqrt(2), h / math.sqrt(2), obstacle.angle)
    if isinstance(obstacle, Circle):
        return _normalise(*obstacle.center, obstacle.radius, obstacle.radius, 0.0)
    if isinstance(obstacle, Polygon):
        return fit_ellipse(np.asarray(obstacle.vertices))
    raise ValueError(f"no enclosing ellipse for {type(obstacle).__name__}")


@functools.lru_cache(maxsize=64)
def scene_ellipses(scene: Scene) -> np.ndarray:
    """(M, 5) enclosing ellipses of the scene's obstacles, in obstacle order (road boundaries excluded);
    read-only (kept for the last few scenes: the env and the leader both ask at every reset)."""
    out = np.asarray([obstacle_ellipse(o) for o in scene.obstacles], dtype=float).reshape(-1, 5)
    out.setflags(write=False)
    return out


_T = np.linspace(0.0, 2.0 * np.pi, 96, endpoint=False)


def inflate(ellipses, margin: float) -> np.ndarray:
    """Ellipses grown to contain every point within ``margin`` [m] of the originals (R_v + a safety margin).

    Adding the margin to both semi-axes is not enough where the curvature is high, so both axes are then
    scaled by the largest rho of the offset curve (sampled at 96 points, plus 0.1 %).
    """
    e = np.array(ellipses, dtype=float).reshape(-1, 5)
    if len(e) == 0 or margin <= 0:
        return e
    A, B = e[:, 2:3], e[:, 3:4]
    c, s = np.cos(_T)[None, :], np.sin(_T)[None, :]
    nx, ny = c / A, s / B
    nrm = np.hypot(nx, ny)
    px, py = A * c + margin * nx / nrm, B * s + margin * ny / nrm  # offset curve in the ellipse frame
    A2, B2 = A + margin, B + margin
    k = np.sqrt(np.max((px / A2) ** 2 + (py / B2) ** 2, axis=1, keepdims=True)) * 1.001
    k = np.maximum(k, 1.0)
    e[:, 2:3], e[:, 3:4] = A2 * k, B2 * k
    return e


def to_frames(ellipses, poses) -> np.ndarray:
    """Ellipses (M, 5) in the frames of each of the (N, 3) ``poses``: (N, M, 5) (:func:`frames_batch` for one
    world)."""
    e = np.asarray(ellipses, dtype=float).reshape(-1, 5)
    poses = np.asarray(poses, dtype=float)
    return frames_batch((e[:, 0] + 1j * e[:, 1])[None], e[None, :, 2:5], (poses[:, 0] + 1j * poses[:, 1])[None], poses[None, :, 2])[0]


def frames_batch(centres: np.ndarray, shapes: np.ndarray, z: np.ndarray, theta: np.ndarray, rot: np.ndarray | None = None,
                 count: np.ndarray | None = None) -> np.ndarray:
    """Ellipses in vehicle frames for k worlds at once: centres (k, M) complex (x + iy), shapes (k, M, 3)
    rows (A, B, Omega), frames with origins ``z`` (k, N) complex and headings ``theta`` (k, N); returns
    (k, N, M, 5) rows (x, y, A, B, Omega) with Omega wrapped to [-pi/2, pi/2) (an ellipse is symmetric
    under Omega + pi). The centre offset is (c - z) exp(-i theta); ``rot`` (k, N): exp(-i theta) as
    cos(theta) - i sin(theta) where the caller has it; ``count`` (k,): world c's rows from count[c] on are
    zeros (default: none)."""
    if rot is None:
        rot = np.cos(theta) - 1j * np.sin(theta)
    k, M = centres.shape
    if shapes.shape != (k, M, 3) or z.shape[0] != k or np.shape(theta) != z.shape or np.shape(rot) != z.shape:
        raise ValueError(f"frames_batch needs centres (k, M), shapes (k, M, 3), z, theta and rot (k, N): got {centres.shape}, "
                         f"{shapes.shape}, {z.shape}, {np.shape(theta)}, {np.shape(rot)}")
    count = np.full(k, M, dtype=np.int64) if count is None else np.ascontiguousarray(count, dtype=np.int64).reshape(-1)
    if len(count) != k:
        raise ValueError(f"frames_batch needs one count per world ({k}), got {len(count)}")
    out = np.empty(z.shape + (M, 5))
    _frames(np.ascontiguousarray(centres, dtype=complex), np.ascontiguousarray(shapes, dtype=float), np.ascontiguousarray(z, dtype=complex),
            np.ascontiguousarray(theta, dtype=float), np.ascontiguousarray(rot, dtype=complex), count, out)
    return out


@kernel
def _frames(centres, shapes, z, theta, rot, count, out):
    """:func:`frames_batch` into ``out`` (k, N, M, 5)."""
    k, N, M = out.shape[0], out.shape[1], out.shape[2]
    for c in range(k):
        for i in range(N):
            zx, zy, rx, ry = z[c, i].real, z[c, i].imag, rot[c, i].real, rot[c, i].imag
            for m in range(M):
                if m >= count[c]:
                    for j in range(5):
                        out[c, i, m, j] = 0.0
                    continue
                dx, dy = centres[c, m].real - zx, centres[c, m].imag - zy
                out[c, i, m, 0], out[c, i, m, 1] = dx * rx - dy * ry, dx * ry + dy * rx
                out[c, i, m, 2], out[c, i, m, 3] = shapes[c, m, 0], shapes[c, m, 1]
                out[c, i, m, 4] = (shapes[c, m, 2] - theta[c, i] + math.pi / 2) % math.pi - math.pi / 2


def scan_points(ranges, bearings, max_range: float) -> tuple[np.ndarray, np.ndarray]:
    """Hit points (K, 2) in the sensor frame and their beam indices, for beams shorter than max_range."""
    ranges = np.asarray(ranges, dtype=float)
    hit = np.flatnonzero(ranges < max_range - 1e-9)
    r, b = ranges[hit], np.asarray(bearings)[hit]
    return np.column_stack([r * np.cos(b), r * np.sin(b)]), hit


def cluster_scan(points: np.ndarray, beams: np.ndarray, n_beams: int, gap: float = 1.0, full_circle: bool = True):
    """Split hit points into clusters of consecutive beams whose points are within ``gap`` [m].

    A full-circle scan wraps around (the last beam neighbours the first). Returns a list of index arrays
    into ``points``.
    """
    if len(points) == 0:
        return []
    breaks = [0]
    for k in range(1, len(points)):
        if beams[k] != beams[k - 1] + 1 or np.hypot(*(points[k] - points[k - 1])) > gap:
            breaks.append(k)
    clusters = [np.arange(s, e) for s, e in zip(breaks, breaks[1:] + [len(points)])]
    if (
        full_circle
        and len(clusters) > 1
        and beams[0] == 0
        and beams[-1] == n_beams - 1
        and np.hypot(*(points[0] - points[-1])) <= gap
    ):
        clusters[0] = np.concatenate([clusters[-1], clusters[0]])
        clusters.pop()
    return clusters


def ellipses_from_scan(ranges, bearings, max_range: float, gap: float = 1.0, full_circle: bool = True, exclude=None, exclude_radius: float = 0.0) -> np.ndarray:
    """Obstacle ellipses (M, 5) in the sensor frame from one scan: cluster, fit, contain every point.

    ``exclude`` (K, 2) are points (e.g. known vehicles' centres, sensor frame) whose neighbourhood of
    ``exclude_radius`` [m] is dropped from the scan before clustering.
    """
    pts, beams = scan_points(ranges, bearings, max_range)
    if exclude is not None and len(exclude) and len(pts):
        ex = np.asarray(exclude, dtype=float).reshape(-1, 2)
        near = np.min(np.linalg.norm(pts[:, None, :] - ex[None, :, :], axis=2), axis=1) <= exclude_radius
        pts, beams = pts[~near], beams[~near]
    out = [fit_ellipse(pts[idx]) for idx in cluster_scan(pts, beams, len(bearings), gap, full_circle)]
    return np.asarray(out, dtype=float).reshape(-1, 5)
