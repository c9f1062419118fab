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


def kernel(fn):
    """``fn`` compiled (see the module docstring)."""
    return numba.njit(cache=True, error_model="numpy", fastmath=False, parallel=False)(fn)
