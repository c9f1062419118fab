"""The one way fleet_env compiles the kernels of its step: :func:`kernel` (``numba.njit``).

* ``cache=True``: the machine code is kept between runs (the first run on a machine compiles each kernel
  once, on its first call). numba keeps it next to the source (``__pycache__``) where that is writable,
  else in the user's cache (``~/.cache/numba``), or in ``NUMBA_CACHE_DIR`` when that is set; it writes each
  file under a temporary name and renames it, so parallel test workers do not corrupt it.
* ``error_model="numpy"``: a float division by zero gives inf or NaN, as in numpy (the kernels guard the
  cases that matter explicitly, so the plain-Python debugging path below gives the same results).
* no ``fastmath`` (results stay deterministic and portable) and no threads (``parallel`` off).

``NUMBA_DISABLE_JIT=1`` runs every kernel as plain Python: slow, but steppable in a debugger.
"""

from __future__ import annotations

import numba
import numpy as np


def kernel(fn):
    """``fn`` compiled (see the module docstring)."""
    return numba.njit(cache=True, error_model="numpy", fastmath=False, parallel=False)(fn)


def flat_args(values, own=None):
    """Arguments of an element-wise kernel: ``values`` broadcast together over their leading axes (value
    i's last ``own[i]`` axes are its own, a row per element: an ellipse's 5 numbers, a pose's 3; default
    none), each as a contiguous float array with one row per element. Returns ``(shape, arrays)``: the
    elements' broadcast shape and the arrays, (n,) or (n, *own axes) with n = prod(shape)."""
    arrays = [np.asarray(v, dtype=float) for v in values]
    own = [0] * len(arrays) if own is None else list(own)
    tails = [a.shape[a.ndim - k:] if k else () for a, k in zip(arrays, own)]
    shape = np.broadcast_shapes(*(a.shape[: a.ndim - k] for a, k in zip(arrays, own)))
    # (np.broadcast_to only where a value's shape differs: it costs microseconds a call, and the hot path's
    # values mostly have the common shape already)
    return shape, [np.ascontiguousarray(a if a.shape == shape + t else np.broadcast_to(a, shape + t)).reshape((-1,) + t)
                   for a, t in zip(arrays, tails)]
