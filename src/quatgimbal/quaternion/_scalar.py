"""Shared pieces of the public functions: constants and the single-quaternion fast path's
input test (plain Python floats or None)."""

from __future__ import annotations

import math
import sys

import numpy as np

from ._check import (
    F64 as _F64,
)

_nd = np.ndarray
_array = np.array
_isfinite = math.isfinite
_sqrt = math.sqrt
_atan2 = math.atan2
_sin = math.sin
_cos = math.cos
_PI = math.pi
_INF = math.inf
_EXP_MAX = math.log(sys.float_info.max)
#: antiparallel threshold of from_two_vectors: |â + b̂| below sqrt(eps)
_ANTIPARALLEL = 2.0 ** -26
#: from_matrix accepts |det − 1| and max |MᵀM − I| up to this by default
MATRIX_ATOL = 1e-6




def _floats(x, size: int):
    """``x`` as a tuple of ``size`` Python floats if it is a float64 ndarray of shape (size,)
    or a list/tuple of ``size`` numbers; None otherwise (the validating path takes over)."""
    if type(x) is _nd:
        if x.shape == (size,) and x.dtype is _F64:
            return x.tolist()
        return None
    if type(x) in (list, tuple) and len(x) == size:
        try:
            return [float(c) for c in x]
        except (TypeError, ValueError):
            return None
    return None


def _single(q) -> tuple[float, float, float, float] | None:
    """(x, y, z, w) as Python floats if ``q`` is one finite quaternion, else None."""
    c = _floats(q, 4)
    if c is not None and _isfinite(c[0] + c[1] + c[2] + c[3]):
        return c
    return None


def _single3(v) -> tuple[float, float, float] | None:
    """(x, y, z) as Python floats if ``v`` is one finite 3-vector, else None."""
    c = _floats(v, 3)
    if c is not None and _isfinite(c[0] + c[1] + c[2]):
        return c
    return None
