"""Interpolation (slerp), distances and continuity of quaternion sequences.

Public through :mod:`quatgimbal.quaternion`."""

from __future__ import annotations

import numpy as np

from . import _batch
from ._algebra import conjugate
from ._check import MIN_NORM2 as _MIN_NORM2
from ._check import as_rotation as _as_rotation
from ._check import as_scalars as _as_scalars
from ._check import as_shaped as _as_shaped
from ._check import norm2 as _norm2
from ._scalar import _INF, _array, _atan2, _isfinite, _sin, _single, _sqrt


def slerp(q0, q1, t) -> np.ndarray:
    """Spherical linear interpolation from ``q0`` (t = 0) to ``q1`` (t = 1), unit (..., 4).

    Shortest path: ``q1`` is negated where ``q0·q1 < 0``, so the turn is at most 180°.
    ``q0``, ``q1`` (..., 4) are normalised; ``t`` is a scalar or an array; all three
    broadcast (one pair with N values of t, N pairs with one t, or N pairs with N t).
    Any real ``t`` is allowed: outside [0, 1] the same great circle is continued at the
    same angular speed (extrapolation; the result stays unit, and the rotation angle
    from ``q0`` is ``|t|`` times the angle to ``q1``, wrapped to [0, π]).

    Numerics: with ``Ω`` (the half rotation angle, in [0, π/2] after the flip) from an
    atan2, the weights are ``sin((1−t)Ω)/sin Ω`` and ``sin(tΩ)/sin Ω``: ratios of two
    small but accurately computed numbers, so they keep full precision as ``Ω → 0``;
    ``Ω`` is clamped below at 1e-150, where the weights are exactly ``1 − t`` and ``t``.
    So ``q0 ≈ ±q1`` (including equal inputs) is stable, never NaN; results agree with
    the exact slerp to ~1e-15 for every Ω and for t in [−1, 2].
    """
    a = _single(q0)
    b = _single(q1)
    if a is not None and b is not None and isinstance(t, (float, int)) and _isfinite(t):
        result = _slerp_single(a, b, t)
        if result is not None:
            return _array(result)
    q0 = _as_shaped(q0, "q0", 4)
    q1 = _as_shaped(q1, "q1", 4)
    t = _as_scalars(t, "t")
    try:
        return _batch.slerp(q0, q1, t)
    except _batch.InvalidInput:
        _as_rotation(q0, "q0")
        _as_rotation(q1, "q1")
        raise


def _slerp_single(a, b, t):
    x0, y0, z0, w0 = a
    x1, y1, z1, w1 = b
    n0 = x0 * x0 + y0 * y0 + z0 * z0 + w0 * w0
    n1 = x1 * x1 + y1 * y1 + z1 * z1 + w1 * w1
    if not (_MIN_NORM2 <= n0 < _INF and _MIN_NORM2 <= n1 < _INF):
        return None
    k0 = 1.0 / _sqrt(n0)
    k1 = 1.0 / _sqrt(n1)
    if x0 * x1 + y0 * y1 + z0 * z1 + w0 * w1 < 0.0:
        k1 = -k1
    x0, y0, z0, w0 = x0 * k0, y0 * k0, z0 * k0, w0 * k0
    x1, y1, z1, w1 = x1 * k1, y1 * k1, z1 * k1, w1 * k1
    dx, dy, dz, dw = x0 - x1, y0 - y1, z0 - z1, w0 - w1
    sx, sy, sz, sw = x0 + x1, y0 + y1, z0 + z1, w0 + w1
    omega = 2.0 * _atan2(_sqrt(dx * dx + dy * dy + dz * dz + dw * dw),
                         _sqrt(sx * sx + sy * sy + sz * sz + sw * sw))
    if omega == 0.0:
        c0, c1 = 1.0 - t, t
    else:
        s = _sin(omega)
        c0 = _sin((1.0 - t) * omega) / s
        c1 = _sin(t * omega) / s
    return (c0 * x0 + c1 * x1, c0 * y0 + c1 * y1, c0 * z0 + c1 * z1, c0 * w0 + c1 * w1)


def angle_between(p, q) -> np.ndarray:
    """Angle (...) in [0, π] of the rotation taking ``p`` to ``q``: the angle of ``p* q``.

    Sign-independent (``±p``, ``±q`` give the same angle); inputs need not be unit.
    """
    a = _single(p)
    b = _single(q)
    if a is not None and b is not None:
        x1, y1, z1, w1 = a
        x2, y2, z2, w2 = b
        if _MIN_NORM2 <= x1 * x1 + y1 * y1 + z1 * z1 + w1 * w1 < _INF and \
                _MIN_NORM2 <= x2 * x2 + y2 * y2 + z2 * z2 + w2 * w2 < _INF:
            # vector part of p* q: w1 v2 − w2 v1 − v1 × v2
            rx = w1 * x2 - w2 * x1 - (y1 * z2 - z1 * y2)
            ry = w1 * y2 - w2 * y1 - (z1 * x2 - x1 * z2)
            rz = w1 * z2 - w2 * z1 - (x1 * y2 - y1 * x2)
            rw = x1 * x2 + y1 * y2 + z1 * z2 + w1 * w2
            return np.float64(2.0 * _atan2(_sqrt(rx * rx + ry * ry + rz * rz), abs(rw)))
    p, _ = _as_rotation(p, "p")
    q, _ = _as_rotation(q, "q")
    r = _batch.multiply(conjugate(p), q)
    return 2.0 * np.arctan2(np.sqrt(_norm2(r[..., :3])), np.abs(r[..., 3]))


def canonical(q) -> np.ndarray:
    """``q`` or ``−q``, whichever has ``w > 0``; for ``w == 0`` the first nonzero of x, y, z is made positive.

    The result is the unique representative of the rotation (not normalised).
    """
    s = _single(q)
    if s is not None:
        x, y, z, w = s
        if _MIN_NORM2 <= x * x + y * y + z * z + w * w < _INF:
            first = w if w != 0.0 else x if x != 0.0 else y if y != 0.0 else z
            return _array((-x, -y, -z, -w) if first < 0.0 else (x, y, z, w))
    q, _ = _as_rotation(q, "q")
    x, y, z, w = np.moveaxis(q, -1, 0)
    flip = (w < 0) | ((w == 0) & ((x < 0) | ((x == 0) & ((y < 0) | ((y == 0) & (z < 0))))))
    return np.where(flip[..., None], -q, q)


def make_continuous(qs, axis: int = 0) -> np.ndarray:
    """Flip signs of a sequence so consecutive quaternions have a dot product >= 0.

    ``qs`` (..., 4) is a sequence along ``axis`` (any axis but the last); the first
    element keeps its sign, each following one is negated where needed. The rotations
    are unchanged (double cover); use it before interpolating or differentiating logs.
    """
    qs, _ = _as_rotation(qs, "qs")
    if qs.ndim < 2:
        raise ValueError(f"qs: expected a sequence of shape (n, ..., 4), got {qs.shape}")
    if not -qs.ndim <= axis < qs.ndim or axis % qs.ndim == qs.ndim - 1:
        raise ValueError(f"axis: expected a leading axis of qs (shape {qs.shape}), got {axis}")
    seq = np.moveaxis(qs, axis % qs.ndim, 0)
    dots = np.einsum("...i,...i->...", seq[1:], seq[:-1])
    flips = np.cumsum(dots < 0.0, axis=0) % 2 == 1
    out = seq.copy()
    out[1:][flips] *= -1.0
    return np.moveaxis(out, 0, axis % qs.ndim)
