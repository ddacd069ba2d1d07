"""The algebra: product, conjugate, inverse, norm, rotation of vectors.

Public through :mod:`quatgimbal.quaternion`."""

from __future__ import annotations

import numpy as np

from . import _batch
from ._check import MIN_NORM2 as _MIN_NORM2
from ._check import all_finite as _all_finite
from ._check import as_array as _as_array
from ._check import as_quat as _as_quat
from ._check import as_rotation as _as_rotation
from ._check import as_shaped as _as_shaped
from ._check import as_unit as _as_unit
from ._check import norm2 as _norm2
from ._scalar import _INF, _array, _single, _single3, _sqrt


def identity(shape=()) -> np.ndarray:
    """Identity quaternions ``(0, 0, 0, 1)`` of shape ``shape + (4,)``."""
    shape = (shape,) if isinstance(shape, (int, np.integer)) else tuple(shape)
    out = np.zeros(shape + (4,))
    out[..., 3] = 1.0
    return out


def multiply(p, q) -> np.ndarray:
    """Hamilton product ``p q`` = ``(v×v' + s v' + s' v, s s' − v·v')``, shape broadcast (..., 4).

    For unit quaternions this composes rotations: ``rotate(multiply(p, q), v) ==
    rotate(p, rotate(q, v))`` (``q`` first). Inputs are used as given (no normalisation).
    """
    a = _single(p)
    b = _single(q)
    if a is not None and b is not None:
        x1, y1, z1, w1 = a
        x2, y2, z2, w2 = b
        return _array((
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ))
    p = _as_shaped(p, "p", 4)
    q = _as_shaped(q, "q", 4)
    out = _batch.multiply(p, q)
    if not _all_finite(out):  # NaN or inf in, or an overflow
        _as_quat(p, "p")
        _as_quat(q, "q")
    return out


def conjugate(q) -> np.ndarray:
    """Conjugate ``(−v, s)`` of ``q`` (..., 4); the inverse rotation for unit ``q``."""
    s = _single(q)
    if s is not None:
        return _array((-s[0], -s[1], -s[2], s[3]))
    q = _as_quat(q, "q")
    out = np.negative(q)
    out[..., 3] = q[..., 3]
    return out


def inverse(q) -> np.ndarray:
    """Multiplicative inverse ``conjugate(q) / |q|²`` (..., 4); ``q`` must be nonzero."""
    s = _single(q)
    if s is not None:
        x, y, z, w = s
        n2 = x * x + y * y + z * z + w * w
        if _MIN_NORM2 <= n2 < _INF:
            k = 1.0 / n2
            return _array((-x * k, -y * k, -z * k, w * k))
    q, n2 = _as_rotation(q, "q")
    out = q / (-n2)[..., None]
    out[..., 3] = -out[..., 3]
    return out


def norm(q) -> np.ndarray:
    """Euclidean norm ``|q|`` over the last axis, shape (...) (a numpy float64 for one q)."""
    s = _single(q)
    if s is not None:
        x, y, z, w = s
        return np.float64(_sqrt(x * x + y * y + z * z + w * w))
    q = _as_quat(q, "q")
    return np.sqrt(_norm2(q))


def normalize(q) -> np.ndarray:
    """``q / |q|`` (..., 4); the unit quaternion of the rotation ``q`` represents."""
    s = _single(q)
    if s is not None:
        x, y, z, w = s
        n2 = x * x + y * y + z * z + w * w
        if _MIN_NORM2 <= n2 < _INF:
            k = 1.0 / _sqrt(n2)
            return _array((x * k, y * k, z * k, w * k))
    return _as_unit(q, "q")


def rotate(q, v) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by ``q`` (..., 4): the vector part of ``q (v, 0) q*``.

    A non-unit ``q`` is taken as the rotation it represents: the result is
    ``q (v, 0) q⁻¹`` (i.e. divided by ``|q|²``), so lengths are always preserved.
    Leading dimensions broadcast; returns (..., 3).
    """
    sq = _single(q)
    sv = _single3(v)
    if sq is not None and sv is not None:
        x, y, z, w = sq
        a, b, c = sv
        n2 = x * x + y * y + z * z + w * w
        if _MIN_NORM2 <= n2 < _INF:
            k = 2.0 / n2
            tx = y * c - z * b
            ty = z * a - x * c
            tz = x * b - y * a
            return _array((
                a + k * (w * tx + y * tz - z * ty),
                b + k * (w * ty + z * tx - x * tz),
                c + k * (w * tz + x * ty - y * tx),
            ))
    q = _as_shaped(q, "q", 4)
    v = _as_shaped(v, "v", 3)
    try:
        out = _batch.rotate(q, v)
    except _batch.InvalidInput:
        _as_rotation(q, "q")
        raise
    if not _all_finite(out):
        _as_array(v, "v", 3)
    return out
