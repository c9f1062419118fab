"""Two namespaces for the same formulas: numpy (vectorised over vehicles) and Python floats (``math``).

The controllers and the kinematics are written once against ``xp``; :func:`namespace` picks ``np`` for
arrays and :data:`scalar` for plain floats, where numpy's per-call overhead would dominate (the leader is
one vehicle).
"""

from __future__ import annotations

import math

import numpy as np


class _Scalar:
    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    tan = staticmethod(math.tan)
    arctan = staticmethod(math.atan)
    arctan2 = staticmethod(math.atan2)
    hypot = staticmethod(math.hypot)
    sqrt = staticmethod(math.sqrt)

    @staticmethod
    def clip(x, lo, hi):
        return min(max(x, lo), hi)

    @staticmethod
    def safe_div(a, b):
        """a / b, 0 where b == 0."""
        return a / b if b != 0.0 else 0.0

    @staticmethod
    def sinc_half(half):
        """sin(half) / half, exactly 1 at 0."""
        return math.sin(half) / half if half != 0.0 else 1.0


class _Numpy:
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    tan = staticmethod(np.tan)
    arctan = staticmethod(np.arctan)
    arctan2 = staticmethod(np.arctan2)
    hypot = staticmethod(np.hypot)
    sqrt = staticmethod(np.sqrt)

    @staticmethod
    def clip(x, lo, hi):
        return np.minimum(np.maximum(x, lo), hi)

    @staticmethod
    def safe_div(a, b):
        b = np.asarray(b, dtype=float)
        a = np.broadcast_to(np.asarray(a, dtype=float), np.broadcast_shapes(np.shape(a), b.shape))
        return np.divide(a, b, out=np.zeros(a.shape), where=b != 0.0)

    @staticmethod
    def sinc_half(half):
        # sin(h) / h with h = 1e-300 where h == 0: sin(1e-300) == 1e-300, so exactly 1 there (np.sinc's trick)
        safe = np.where(half == 0.0, 1e-300, half)
        return np.sin(safe) / safe


scalar = _Scalar()
numpy = _Numpy()


def namespace(*values):
    """``scalar`` when every value is a Python (or numpy) float or int, else ``numpy``."""
    for v in values:
        if type(v) is not float and not isinstance(v, (float, int)):  # exact floats: the quick test
            return numpy
    return scalar
