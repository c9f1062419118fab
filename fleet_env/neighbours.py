"""The neighbours observation term: each follower's k nearest other vehicles, in one compiled kernel.

For every follower i of every copy: every other vehicle m (the leader included) as seen from i's
footprint centre, in i's frame: (dx, dy) from centre to centre and (dvx, dvy), the difference of the
footprint centres' velocities (v along the heading plus omega x offset, omega = v tan(gamma) / l_b,
eq. (1)). The ``k`` nearest, nearest first (ties by index); rows past the vehicles there are
(``missing``, 0, 0, 0). Also the nearest one's distance (inf with no other vehicle).
"""

from __future__ import annotations

import math

import numpy as np

from fleet_env._jit import kernel


def neighbours(z, u, v, gamma, center_offset: float, wheelbase: float, k: int, missing: float) -> tuple[np.ndarray, np.ndarray]:
    """(k, N, 4 k) rows (dx, dy, dvx, dvy) of each follower's ``k`` nearest vehicles and the nearest
    distances (k, N), for vehicles at complex rear axles ``z`` (copies, V), headings ``u`` = exp(i theta),
    speeds ``v`` and steering ``gamma`` (copies, V) (the module docstring)."""
    K, V = z.shape
    out = np.empty((K, V - 1, 4 * k))
    nearest = np.empty((K, V - 1))
    _nearest_vehicles(np.ascontiguousarray(z, dtype=complex), np.ascontiguousarray(u, dtype=complex), np.ascontiguousarray(v, dtype=float),
                      np.ascontiguousarray(gamma, dtype=float), float(center_offset), float(wheelbase), float(missing), out, nearest)
    return out, nearest


@kernel
def _nearest_vehicles(z, u, v, gamma, off, wheelbase, missing, out, nearest):
    """:func:`neighbours` into ``out`` (K, N, 4 k) and ``nearest`` (K, N)."""
    K, V = z.shape
    k = out.shape[2] // 4
    centre = np.empty(V, dtype=np.complex128)
    velocity = np.empty(V, dtype=np.complex128)
    dist = np.empty(V)
    taken = np.empty(V, dtype=np.bool_)
    for c in range(K):
        for m in range(V):
            centre[m] = z[c, m] + off * u[c, m]
            velocity[m] = u[c, m] * (v[c, m] + 1j * (v[c, m] * (math.tan(gamma[c, m]) / wheelbase) * off))
        for i in range(1, V):
            for m in range(V):
                dist[m] = math.inf if m == i else abs(centre[m] - centre[i])
                taken[m] = False
            nearest[c, i - 1] = math.inf
            frame = u[c, i].conjugate()
            for j in range(k):
                best = -1
                for m in range(V):  # the nearest not yet taken (ties: the lower index)
                    if m != i and not taken[m] and (best < 0 or dist[m] < dist[best]):
                        best = m
                row = 4 * j
                if best < 0:
                    out[c, i - 1, row], out[c, i - 1, row + 1], out[c, i - 1, row + 2], out[c, i - 1, row + 3] = missing, 0.0, 0.0, 0.0
                    continue
                taken[best] = True
                if j == 0:
                    nearest[c, i - 1] = dist[best]
                p = (centre[best] - centre[i]) * frame
                w = (velocity[best] - velocity[i]) * frame
                out[c, i - 1, row], out[c, i - 1, row + 1], out[c, i - 1, row + 2], out[c, i - 1, row + 3] = p.real, p.imag, w.real, w.imag
