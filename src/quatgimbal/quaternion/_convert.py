"""Rotation matrices, Euler angles and the (w, x, y, z) boundary.

Public through :mod:`quatgimbal.quaternion`."""

from __future__ import annotations

import math

import numpy as np

from . import _batch, _euler, _matrix
from ._check import F64 as _F64
from ._check import MIN_NORM2 as _MIN_NORM2
from ._check import as_array as _as_array
from ._check import as_float_array as _as_float_array
from ._check import as_quat as _as_quat
from ._check import as_rotation as _as_rotation
from ._check import as_shaped as _as_shaped
from ._check import check_finite as _check_finite
from ._scalar import _INF, MATRIX_ATOL, _array, _nd, _single, _single3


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
    single = _to_euler_single(q, seq, degrees)
    if single is not None:
        return _array(single)
    axes, extrinsic = _euler.parse_sequence(seq)
    q, _ = _as_rotation(q, "q")
    angles = _euler.to_euler(q, axes, extrinsic)
    return np.degrees(angles) if degrees else angles


def to_euler_floats(q, seq: str, degrees: bool = False) -> tuple[float, float, float]:
    """:func:`to_euler` of one quaternion as a tuple of plain floats (the same bits, the
    same validation and errors), without the array: for a loop's hot path."""
    single = _to_euler_single(q, seq, degrees)
    return single if single is not None else tuple(to_euler(q, seq, degrees).tolist())


def _to_euler_single(q, seq: str, degrees: bool):
    """The angles of one finite nonzero quaternion in plain floats; None for anything else."""
    axes, extrinsic = _euler.parse_sequence(seq)
    s = _single(q)
    if s is None or not _MIN_NORM2 <= s[0] * s[0] + s[1] * s[1] + s[2] * s[2] + s[3] * s[3] < _INF:
        return None
    a, b, c = _euler.to_euler_single(s, axes, extrinsic)
    if degrees:
        a, b, c = math.degrees(a), math.degrees(b), math.degrees(c)
    return a, b, c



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
