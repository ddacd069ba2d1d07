"""Axis-angle, rotation vectors, exp and log, and the turn between two vectors.

Public through :mod:`quatgimbal.quaternion`."""

from __future__ import annotations

import math

import numpy as np

from ._check import MIN_NORM2 as _MIN_NORM2
from ._check import as_array as _as_array
from ._check import as_direction as _as_direction
from ._check import as_quat as _as_quat
from ._check import as_rotation as _as_rotation
from ._check import as_scalars as _as_scalars
from ._check import norm2 as _norm2
from ._check import place as _place
from ._scalar import (
    _ANTIPARALLEL,
    _EXP_MAX,
    _INF,
    _PI,
    _array,
    _atan2,
    _cos,
    _isfinite,
    _sin,
    _single,
    _single3,
    _sqrt,
)


def _perpendicular(a: np.ndarray) -> np.ndarray:
    """Unit vectors ⊥ ``a`` (..., 3): ``normalize(a × e_k)``, k = index of smallest |a_k|."""
    k = np.argmin(np.abs(a), axis=-1)
    e = np.zeros_like(a)
    np.put_along_axis(e, k[..., None], 1.0, axis=-1)
    axis = np.cross(a, e)
    return axis / np.sqrt(_norm2(axis))[..., None]


def from_two_vectors(a, b) -> np.ndarray:
    """Shortest-arc unit quaternion (..., 4) turning the direction of ``a`` onto that of ``b``.

    Built on the theorem that ``(v0 × v1, v0·v1)`` for unit v0, v1 turns v0 by twice the
    angle from v0 to v1: with the half-way vector ``h = (â + b̂)/|â + b̂|`` the result is
    ``(â × h, â·h)``. ``a`` and ``b`` (..., 3) need not be unit but must be nonzero.

    Antiparallel input (``|â + b̂| < 2**-26``) gives the 180° turn about the axis
    ``normalize(â × e_k)``, where ``e_k`` is the coordinate axis of the smallest
    ``|â_k|`` (first on ties): e.g. x → −x turns about +z, z → −z about +y. Accuracy of
    the mapped direction degrades like ``1e-16 / |â + b̂|`` towards antiparallel.
    """
    sa = _single3(a)
    sb = _single3(b)
    if sa is not None and sb is not None:
        result = _from_two_vectors_single(sa, sb)
        if result is not None:
            return _array(result)
    a, na = _as_direction(a, "a")
    b, nb = _as_direction(b, "b")
    a = a / na[..., None]
    b = b / nb[..., None]
    a, b = np.broadcast_arrays(a, b)
    h = a + b
    hn = np.sqrt(_norm2(h))
    anti = hn < _ANTIPARALLEL
    safe = np.where(anti, 1.0, hn)
    out = np.empty(a.shape[:-1] + (4,))
    out[..., :3] = np.cross(a, b) / safe[..., None]  # â × h
    out[..., 3] = 0.5 * hn  # â·h = (1 + â·b̂)/|â + b̂| = |â + b̂|/2, without cancellation
    if anti.any():
        out[anti, :3] = _perpendicular(a[anti])
        out[anti, 3] = 0.0
    return out / np.sqrt(_norm2(out))[..., None]


def _from_two_vectors_single(a, b):
    ax, ay, az = a
    bx, by, bz = b
    na2 = ax * ax + ay * ay + az * az
    nb2 = bx * bx + by * by + bz * bz
    if not (_MIN_NORM2 <= na2 < _INF and _MIN_NORM2 <= nb2 < _INF):
        return None
    ka, kb = 1.0 / _sqrt(na2), 1.0 / _sqrt(nb2)
    ax, ay, az, bx, by, bz = ax * ka, ay * ka, az * ka, bx * kb, by * kb, bz * kb
    hx, hy, hz = ax + bx, ay + by, az + bz
    hn = _sqrt(hx * hx + hy * hy + hz * hz)
    if hn < _ANTIPARALLEL:
        return None
    x, y, z, w = (ay * bz - az * by) / hn, (az * bx - ax * bz) / hn, (ax * by - ay * bx) / hn, 0.5 * hn
    k = 1.0 / _sqrt(x * x + y * y + z * z + w * w)
    return x * k, y * k, z * k, w * k


def from_axis_angle(axis, angle) -> np.ndarray:
    """Unit quaternion ``(sin(θ/2) n̂, cos(θ/2))`` (..., 4) of a right-handed turn by ``angle``.

    ``axis`` (..., 3) is normalised (must be nonzero); ``angle`` (...) in radians, any
    real value; shapes broadcast.
    """
    n = _single3(axis)
    if n is not None and isinstance(angle, (float, int)):
        x, y, z = n
        n2 = x * x + y * y + z * z
        if _MIN_NORM2 <= n2 < _INF and _isfinite(angle):
            h = 0.5 * angle
            k = _sin(h) / _sqrt(n2)
            return _array((x * k, y * k, z * k, _cos(h)))
    axis, length = _as_direction(axis, "axis")
    angle = _as_scalars(angle, "angle")
    half = 0.5 * angle
    k = np.sin(half) / length
    shape = np.broadcast_shapes(axis.shape[:-1], angle.shape)
    out = np.empty(shape + (4,))
    out[..., :3] = axis * k[..., None]
    out[..., 3] = np.cos(half)
    return out


def _norm3(v: np.ndarray) -> np.ndarray:
    """|v| over the last axis without underflow (tiny rotation angles keep full precision)."""
    scale = np.abs(v).max(axis=-1)
    safe = np.where(scale == 0.0, 1.0, scale)
    return np.sqrt(_norm2(v / safe[..., None])) * scale


def to_axis_angle(q) -> tuple[np.ndarray, np.ndarray]:
    """``(axis, angle)`` of the rotation ``q``: unit axis (..., 3), angle (...) in [0, π].

    The shortest representation is returned (``q`` and ``−q`` give the same result).
    At the identity the angle is 0 and the axis is +x by convention.
    """
    s = _single(q)
    if s is not None:
        x, y, z, w = s
        if _MIN_NORM2 <= x * x + y * y + z * z + w * w < _INF:
            if w < 0.0:
                x, y, z, w = -x, -y, -z, -w
            vn = math.hypot(x, y, z)  # no underflow for tiny angles
            if vn == 0.0:
                return _array((1.0, 0.0, 0.0)), np.float64(0.0)
            # Scale by the largest component first: subnormal components carry too few
            # bits for a unit-length quotient.
            # (Where the CPU flushes subnormals to zero, such an axis is the identity's.)
            m = max(abs(x), abs(y), abs(z))
            x, y, z = x / m, y / m, z / m
            un = math.hypot(x, y, z)
            if not 0.0 < un < _INF:
                return _array((1.0, 0.0, 0.0)), np.float64(2.0 * _atan2(vn, w))
            return _array((x / un, y / un, z / un)), np.float64(2.0 * _atan2(vn, w))
    q, _ = _as_rotation(q, "q")
    v = q[..., :3] * np.where(q[..., 3] < 0.0, -1.0, 1.0)[..., None]
    vn = _norm3(v)
    angle = 2.0 * np.arctan2(vn, np.abs(q[..., 3]))
    zero = vn == 0.0
    scale = np.max(np.abs(v), axis=-1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        v = v / np.where(zero, 1.0, scale)[..., None]
        un = _norm3(v)
        zero |= ~((un > 0.0) & (un < np.inf))  # subnormals flushed to zero by the CPU
        axis = v / np.where(zero, 1.0, un)[..., None]
    axis[zero] = (1.0, 0.0, 0.0)
    return axis, angle


def from_rotvec(rotvec) -> np.ndarray:
    """Unit quaternion (..., 4) of the rotation vector ``rotvec`` = axis · angle (rad), (..., 3).

    Any length is accepted (angles beyond π wrap around); the zero vector is the identity.
    """
    s = _single3(rotvec)
    if s is not None:
        x, y, z = s
        angle = math.hypot(x, y, z)
        k = 0.5 if angle == 0.0 else _sin(0.5 * angle) / angle
        return _array((x * k, y * k, z * k, _cos(0.5 * angle)))
    r = _as_array(rotvec, "rotvec", 3)
    angle = _norm3(r)
    out = np.empty(r.shape[:-1] + (4,))
    out[..., :3] = r * (0.5 * np.sinc(angle / (2.0 * _PI)))[..., None]  # sin(θ/2)/θ
    out[..., 3] = np.cos(0.5 * angle)
    return out


def to_rotvec(q) -> np.ndarray:
    """Rotation vector axis · angle (..., 3) of ``q`` with angle in [0, π] (the shortest)."""
    s = _single(q)
    if s is not None:
        x, y, z, w = s
        if _MIN_NORM2 <= x * x + y * y + z * z + w * w < _INF:
            if w < 0.0:
                x, y, z, w = -x, -y, -z, -w
            vn = math.hypot(x, y, z)
            k = 0.0 if vn == 0.0 else 2.0 * _atan2(vn, w) / vn
            return _array((x * k, y * k, z * k))
    q, _ = _as_rotation(q, "q")
    v = q[..., :3] * np.where(q[..., 3] < 0.0, -1.0, 1.0)[..., None]
    vn = _norm3(v)
    angle = 2.0 * np.arctan2(vn, np.abs(q[..., 3]))
    return v * (angle / np.where(vn == 0.0, 1.0, vn))[..., None]


def exp(q) -> np.ndarray:
    """Quaternion exponential of ``q = (v, s)`` (..., 4): ``e^s (sin|v| v/|v|, cos|v|)``.

    For a pure quaternion ``(θ/2 · n, 0)`` this is the unit quaternion of the turn by θ
    about n, so ``exp(log(q)) == q`` for unit q. Full precision for tiny ``|v|`` (the
    factor sin|v|/|v| is evaluated directly, 1 at v = 0). A scalar part above
    ``log(float max)`` ≈ 709.78 would overflow and is rejected (ValueError naming it).
    """
    s = _single(q)
    if s is not None and s[3] <= _EXP_MAX:
        x, y, z, w = s
        vn = math.hypot(x, y, z)
        e = math.exp(w)
        k = e if vn == 0.0 else e * _sin(vn) / vn
        return _array((x * k, y * k, z * k, e * _cos(vn)))
    q = _as_quat(q, "q")
    too_big = q[..., 3] > _EXP_MAX
    if too_big.any():
        index = tuple(np.argwhere(too_big)[0]) if too_big.ndim else ()
        raise ValueError(f"{_place('q', index)}: exp overflows float64, scalar part "
                         f"{float(q[index + (3,)]):g} > {_EXP_MAX:.2f}")
    vn = _norm3(q[..., :3])
    e = np.exp(q[..., 3])
    out = np.empty_like(q)
    out[..., :3] = q[..., :3] * (e * np.sinc(vn / _PI))[..., None]
    out[..., 3] = e * np.cos(vn)
    return out


def log(q) -> np.ndarray:
    """Principal quaternion logarithm of nonzero ``q`` (..., 4): ``(atan2(|v|, s) v/|v|, ln|q|)``.

    For a unit quaternion of a turn by θ about n (``w >= 0``) this is ``(θ/2 · n, 0)``;
    the vector part has norm in [0, π] (π for ``q = (0, 0, 0, −1)``, whose direction is
    then +x by convention). ``log`` does not canonicalise: ``log(−q) != log(q)``.
    """
    s = _single(q)
    if s is not None:
        x, y, z, w = s
        n2 = x * x + y * y + z * z + w * w
        if _MIN_NORM2 <= n2 < _INF:
            vn = math.hypot(x, y, z)
            lw = 0.5 * math.log(n2)
            angle = _atan2(vn, w)
            # Direction first, then length: angle / vn overflows for tiny |v| near w = -1.
            ux, uy, uz = (x / vn, y / vn, z / vn) if vn > 0.0 else (0.0, 0.0, 0.0)
            if not _INF > abs(ux) + abs(uy) + abs(uz) > 0.0:  # also subnormals flushed to zero
                return _array((_PI if w < 0.0 else 0.0, 0.0, 0.0, lw))
            return _array((ux * angle, uy * angle, uz * angle, lw))
    q, n2 = _as_rotation(q, "q")
    vn = _norm3(q[..., :3])
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        unit = q[..., :3] / np.where(vn == 0.0, 1.0, vn)[..., None]  # direction first: no overflow
        size = np.abs(unit).sum(axis=-1)
    zero = ~((size > 0.0) & (size < np.inf))  # also subnormals flushed to zero by the CPU
    unit[zero] = 0.0
    out = np.empty_like(q)
    out[..., :3] = unit * np.arctan2(vn, q[..., 3])[..., None]
    out[..., 0] = np.where(zero & (q[..., 3] < 0.0), _PI, out[..., 0])
    out[..., 3] = 0.5 * np.log(n2)
    return out
