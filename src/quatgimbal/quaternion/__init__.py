"""Quaternions for rotations: vectorized, validated, and fast on single quaternions.

Conventions (the same everywhere in quatgimbal)
-----------------------------------------------
* **Component order: scalar last**, ``q = (x, y, z, w)`` = the paper's ``(v, s)`` with
  vector part ``v = (x, y, z)`` and scalar part ``s = w``. MuJoCo's scalar-first
  ``(w, x, y, z)`` is converted only at the boundary with :func:`from_wxyz` /
  :func:`to_wxyz`.
* **Hamilton product**: ``(v, s)(v', s') = (v × v' + s v' + s' v, s s' − v·v')``, so
  ``i j = k``, ``j k = i``, ``k i = j`` and ``i j k = −1``. Conjugate ``(−v, s)``.
* **Active rotations**: the unit quaternion ``q = (sin(θ/2) n, cos(θ/2))`` turns a vector
  by ``θ`` (radians) about the unit axis ``n``, right-handed (counter-clockwise looking
  down ``n``): ``v' = q (v, 0) q*``. Rotations compose like matrices: ``multiply(p, q)``
  applies ``q`` first, then ``p``.
* **Frames**: a quaternion that gives the orientation of frame B in frame A maps
  B-coordinates to A-coordinates, ``v_A = rotate(q_AB, v_B)``, and
  ``q_AC = multiply(q_AB, q_BC)``. :func:`to_matrix` returns the matching ``R_AB`` whose
  columns are B's axes expressed in A. Frames are right-handed.
* **Units**: radians (``degrees=True`` where offered, for the Euler functions only).
* **Double cover**: ``q`` and ``−q`` are the same rotation. Functions that return a
  rotation from other data (:func:`from_matrix`, :func:`from_euler`, ...) return *a*
  representative; use :func:`canonical` for the one with ``w >= 0``.
* **Non-unit inputs** of functions that read a quaternion as a rotation are taken as the
  rotation they represent (``q / |q|``), never rejected for not being unit; purely
  algebraic functions (:func:`multiply`, :func:`conjugate`, :func:`norm`, :func:`exp`,
  ...) use the numbers as given.

Arrays and errors
-----------------
Inputs are array-likes of float64 with shape ``(..., 4)`` (quaternions), ``(..., 3)``
(vectors) or ``(..., 3, 3)`` (matrices); leading dimensions broadcast like numpy. A
wrong shape, NaN or inf, or a zero-norm quaternion where a rotation is needed raises
``ValueError`` naming the argument, the expectation and what arrived, with the index of
the first bad element, e.g. ``"q: expected shape (..., 4), got (3,)"``.

Speed: a call on one quaternion (shape ``(4,)``) takes a pure-Python path costing a few
microseconds; batches use numpy (chunked, without large temporaries, for the hot
operations).
"""

from __future__ import annotations

import math
import sys

import numpy as np

from . import _batch
from . import _euler
from . import _matrix
from ._check import (
    F64 as _F64,
    all_finite as _all_finite,
    MIN_NORM2 as _MIN_NORM2,
    as_array as _as_array,
    as_direction as _as_direction,
    as_float_array as _as_float_array,
    as_quat as _as_quat,
    as_rotation as _as_rotation,
    as_shaped as _as_shaped,
    as_scalars as _as_scalars,
    as_unit as _as_unit,
    check_finite as _check_finite,
    norm2 as _norm2,
    place as _place,
)

__all__ = [
    "identity", "multiply", "conjugate", "inverse", "norm", "normalize", "rotate",
    "from_two_vectors", "from_axis_angle", "to_axis_angle", "from_rotvec", "to_rotvec",
    "exp", "log", "to_matrix", "from_matrix", "from_euler", "to_euler", "slerp",
    "angle_between", "canonical", "make_continuous", "from_wxyz", "to_wxyz",
]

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


# ----------------------------------------------------------------------------- algebra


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


# -------------------------------------------------------------- axis-angle and friends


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


# ---------------------------------------------------------------------------- matrices


def to_matrix(q) -> np.ndarray:
    """Rotation matrices (..., 3, 3) with ``to_matrix(q) @ v == rotate(q, v)``.

    A non-unit ``q`` is taken as the rotation it represents (the matrix is orthonormal).
    """
    s = _single(q)
    if s is not None:
        x, y, z, w = s
        n2 = x * x + y * y + z * z + w * w
        if _MIN_NORM2 <= n2 < _INF:
            k = 2.0 / n2
            xx, yy, zz = k * x * x, k * y * y, k * z * z
            xy, xz, yz = k * x * y, k * x * z, k * y * z
            wx, wy, wz = k * w * x, k * w * y, k * w * z
            out = _array((1.0 - yy - zz, xy - wz, xz + wy,
                          xy + wz, 1.0 - xx - zz, yz - wx,
                          xz - wy, yz + wx, 1.0 - xx - yy))
            out.shape = (3, 3)
            return out
    q = _as_shaped(q, "q", 4)
    try:
        return _batch.to_matrix(q)
    except _batch.InvalidInput:
        _as_rotation(q, "q")
        raise


def from_matrix(matrix, atol: float = MATRIX_ATOL) -> np.ndarray:
    """Unit quaternions (..., 4) of rotation matrices (..., 3, 3) (inverse of :func:`to_matrix`).

    Shepperd's method, branching per matrix on the largest of trace and diagonal, so it
    is accurate for every rotation including 180° turns. A matrix whose determinant
    differs from 1, or whose ``MᵀM`` differs from ``I`` (any entry), by more than
    ``atol`` (default 1e-6) is rejected with a ValueError naming its index; within that
    tolerance the result is the quaternion of the nearest-ish rotation (normalised).
    The sign is arbitrary (double cover); use :func:`canonical` for ``w >= 0``.
    """
    if type(matrix) is _nd and matrix.shape == (3, 3) and matrix.dtype is _F64:
        result = _matrix.from_matrix_single(matrix.tolist(), atol)
        if result is not None:
            return _array(result)
    m = _as_float_array(matrix, "matrix")
    if m.ndim < 2 or m.shape[-2:] != (3, 3):
        raise ValueError(f"matrix: expected shape (..., 3, 3), got {m.shape}")
    _check_finite(m.reshape(m.shape[:-2] + (9,)), "matrix")
    _matrix.check_rotation_matrix(m, "matrix", atol)
    return _matrix.shepperd(m)


# ------------------------------------------------------------------------------- Euler


def from_euler(seq: str, angles, degrees: bool = False) -> np.ndarray:
    """Unit quaternions (..., 4) of Euler angles (..., 3) about the axes of ``seq``.

    ``seq`` is one of the 12 sequences XYZ, XZY, YXZ, YZX, ZXY, ZYX, XYX, XZX, YXY, YZY,
    ZXZ, ZYZ: uppercase = intrinsic (about the moving axes; "XYZ" is Rx(a) Ry(b) Rz(c)),
    lowercase = extrinsic (about the fixed axes; "xyz" is Rz(c) Ry(b) Rx(a)), exactly
    as ``scipy.spatial.transform.Rotation.from_euler``. ``angles`` in radians, or degrees
    with ``degrees=True``.
    """
    axes, extrinsic = _euler.parse_sequence(seq)
    s = _single3(angles)
    if s is not None:
        a, b, c = s
        if degrees:
            a, b, c = math.radians(a), math.radians(b), math.radians(c)
        return _array(_euler.from_euler_single(axes, extrinsic, (a, b, c)))
    angles = _as_array(angles, "angles", 3, " (three Euler angles)")
    if degrees:
        angles = np.radians(angles)
    return _euler.from_euler(axes, extrinsic, angles)


def to_euler(q, seq: str, degrees: bool = False) -> np.ndarray:
    """Euler angles (..., 3) of ``q`` for ``seq`` (see :func:`from_euler`), as scipy's ``as_euler``.

    Ranges: first and third angle in [−π, π]; the middle one in [−π/2, π/2] for
    Tait-Bryan sequences (three different axes) and [0, π] for proper Euler sequences
    (first axis = last axis). Radians, or degrees with ``degrees=True``.

    Gimbal lock: when the middle angle is within 1e-7 rad of its singular values (±π/2
    for Tait-Bryan, 0 or π for proper Euler) only the sum or difference of the other two
    is defined; then a ``UserWarning`` is issued, the third angle is set to 0 and the
    first carries the whole turn (scipy's rule), so ``from_euler`` of the result is
    still the same rotation.
    """
    axes, extrinsic = _euler.parse_sequence(seq)
    s = _single(q)
    if s is not None and _MIN_NORM2 <= s[0] * s[0] + s[1] * s[1] + s[2] * s[2] + s[3] * s[3] < _INF:
        a, b, c = _euler.to_euler_single(s, axes, extrinsic)
        if degrees:
            a, b, c = math.degrees(a), math.degrees(b), math.degrees(c)
        return _array((a, b, c))
    q, _ = _as_rotation(q, "q")
    angles = _euler.to_euler(q, axes, extrinsic)
    return np.degrees(angles) if degrees else angles


# ------------------------------------------------------------------- interpolation etc.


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


def from_wxyz(q) -> np.ndarray:
    """Scalar-first ``(w, x, y, z)`` (MuJoCo) → quatgimbal's ``(x, y, z, w)``, (..., 4)."""
    s = _single(q)
    if s is not None:
        w, x, y, z = s
        return _array((x, y, z, w))
    q = _as_array(q, "q", 4, " (w, x, y, z)")
    return q[..., [1, 2, 3, 0]]


def to_wxyz(q) -> np.ndarray:
    """quatgimbal's ``(x, y, z, w)`` → scalar-first ``(w, x, y, z)`` (MuJoCo), (..., 4)."""
    s = _single(q)
    if s is not None:
        return _array((s[3], s[0], s[1], s[2]))
    q = _as_quat(q, "q")
    return q[..., [3, 0, 1, 2]]
