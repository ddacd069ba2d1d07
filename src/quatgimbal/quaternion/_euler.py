"""Euler angles <-> quaternions (private; the public functions live in ``quaternion``).

Semantics are exactly those of ``scipy.spatial.transform.Rotation``: a sequence is three
letters from x, y, z with no two consecutive letters equal; uppercase means intrinsic
(rotations about the axes of the moving frame, composed left to right: "XYZ" is
R = Rx(a) Ry(b) Rz(c)), lowercase means extrinsic (about the fixed base axes, "xyz" is
R = Rz(c) Ry(b) Rx(a)).

``to_euler`` uses the direct method of Bernardes & Viollet (2022, "Quaternion to Euler
angles conversion: a direct, general and computationally efficient method", PLoS ONE),
as scipy does, so angles agree with scipy to rounding, including the gimbal-lock rule.
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np

from ._batch import multiply as _multiply

AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
SEQUENCES = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX", "XYX", "XZX", "YXY", "YZY", "ZXZ", "ZYZ")
#: the middle angle closer than this (rad) to 0 or pi counts as gimbal lock (scipy's value)
GIMBAL_LOCK_EPS = 1e-7


def _plan(seq: str) -> tuple[tuple[int, int, int], bool]:
    return tuple(AXIS_INDEX[c] for c in seq.lower()), seq.islower()


#: the 24 valid sequences -> (axis indices, extrinsic)
PLANS = {name: _plan(name) for upper in SEQUENCES for name in (upper, upper.lower())}


def parse_sequence(seq) -> tuple[tuple[int, int, int], bool]:
    """Axis indices and ``extrinsic`` flag of ``seq``; ValueError naming an invalid one."""
    plan = PLANS.get(seq) if isinstance(seq, str) else None
    if plan is None:
        raise ValueError(
            f"seq: expected one of {', '.join(SEQUENCES)} (intrinsic) or the same in lowercase "
            f"(extrinsic), got {seq!r}"
        )
    return plan


def from_euler(axes: tuple[int, int, int], extrinsic: bool, angles: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) of the validated angles (..., 3) in radians."""
    half = 0.5 * angles
    s, c = np.sin(half), np.cos(half)
    result = None
    for n, axis in enumerate(axes):
        elementary = np.zeros(angles.shape[:-1] + (4,))
        elementary[..., 3] = c[..., n]
        elementary[..., axis] = s[..., n]
        if result is None:
            result = elementary
        else:
            result = _multiply(elementary, result) if extrinsic else _multiply(result, elementary)
    return result


def from_euler_single(axes: tuple[int, int, int], extrinsic: bool, angles: tuple[float, float, float]):
    """``from_euler`` for one set of angles, in plain Python floats (hot path)."""
    x, y, z, w = 0.0, 0.0, 0.0, 1.0
    for axis, angle in zip(axes, angles):
        s, c = math.sin(0.5 * angle), math.cos(0.5 * angle)
        ex, ey, ez = (s, 0.0, 0.0) if axis == 0 else (0.0, s, 0.0) if axis == 1 else (0.0, 0.0, s)
        if extrinsic:  # e * q
            x, y, z, w = (c * x + ex * w + ey * z - ez * y, c * y - ex * z + ey * w + ez * x,
                          c * z + ex * y - ey * x + ez * w, c * w - ex * x - ey * y - ez * z)
        else:  # q * e
            x, y, z, w = (w * ex + x * c + y * ez - z * ey, w * ey - x * ez + y * c + z * ex,
                          w * ez + x * ey - y * ex + z * c, w * c - x * ex - y * ey - z * ez)
    return x, y, z, w


def _warn_gimbal_lock() -> None:
    warnings.warn(
        "to_euler: gimbal lock (middle angle within 1e-7 rad of its singular value: ±90° for "
        "Tait-Bryan, 0° or 180° for proper Euler sequences); only the sum or difference of the "
        "first and third angles is defined, so the third angle is set to zero",
        UserWarning,
        stacklevel=4,
    )


@functools.lru_cache(maxsize=None)
def _abcd(axes: tuple[int, int, int], extrinsic: bool):
    """Index plan of the method: (i, j, k, symmetric, sign) for the quaternion components."""
    i, j, k = axes if extrinsic else axes[::-1]
    symmetric = i == k
    if symmetric:
        k = 3 - i - j
    return i, j, k, symmetric, (i - j) * (j - k) * (k - i) // 2


def _wrap(angle: float) -> float:
    """Into [−π, π] by one turn (π stays π, as in scipy's as_euler for numpy input)."""
    if angle < -math.pi:
        return angle + 2.0 * math.pi
    if angle > math.pi:
        return angle - 2.0 * math.pi
    return angle


def to_euler_single(q: tuple[float, float, float, float], axes: tuple[int, int, int], extrinsic: bool):
    """``to_euler`` of one quaternion in plain Python floats (hot path)."""
    i, j, k, symmetric, sign = _abcd(axes, extrinsic)
    qi, qj, qk, qw = q[i], q[j], q[k], q[3]
    if symmetric:
        a, b, c, d = qw, qi, qj, qk * sign
    else:
        a, b, c, d = qw - qj, qi + qk * sign, qj + qw, qk * sign - qi
    middle = 2.0 * math.atan2(math.hypot(c, d), math.hypot(a, b))
    half_sum = math.atan2(b, a)
    half_diff = math.atan2(d, c)
    angles = [0.0, middle, 0.0]
    first, third = (0, 2) if extrinsic else (2, 0)
    if abs(middle) <= GIMBAL_LOCK_EPS:
        _warn_gimbal_lock()
        angles[0] = 2.0 * half_sum
    elif abs(middle - math.pi) <= GIMBAL_LOCK_EPS:
        _warn_gimbal_lock()
        angles[0] = 2.0 * half_diff * (-1.0 if extrinsic else 1.0)
    else:
        angles[first] = half_sum - half_diff
        angles[third] = half_sum + half_diff
    if not symmetric:
        angles[third] *= sign
        angles[1] -= 0.5 * math.pi
    return _wrap(angles[0]), _wrap(angles[1]), _wrap(angles[2])


def to_euler(q: np.ndarray, axes: tuple[int, int, int], extrinsic: bool) -> np.ndarray:
    """Angles (..., 3) in radians of the validated quaternions ``q`` (any nonzero norm)."""
    i, j, k, symmetric, sign = _abcd(axes, extrinsic)
    qi, qj, qk, qw = q[..., i], q[..., j], q[..., k], q[..., 3]
    if symmetric:
        a, b, c, d = qw, qi, qj, qk * sign
    else:
        a, b, c, d = qw - qj, qi + qk * sign, qj + qw, qk * sign - qi

    angles = np.zeros(q.shape[:-1] + (3,))
    angles[..., 1] = 2.0 * np.arctan2(np.hypot(c, d), np.hypot(a, b))
    half_sum = np.arctan2(b, a)
    half_diff = np.arctan2(d, c)

    first, third = (0, 2) if extrinsic else (2, 0)
    near_zero = np.abs(angles[..., 1]) <= GIMBAL_LOCK_EPS
    near_pi = np.abs(angles[..., 1] - math.pi) <= GIMBAL_LOCK_EPS
    regular = ~(near_zero | near_pi)
    if not regular.all():
        _warn_gimbal_lock()
    # Locked rows: the whole turn goes into angle 0 and angle 2 stays zero (as scipy).
    angles[..., 0] = np.where(near_zero, 2.0 * half_sum, 2.0 * half_diff * (-1.0 if extrinsic else 1.0))
    angles[..., first] = np.where(regular, half_sum - half_diff, angles[..., first])
    angles[..., third] = np.where(regular, half_sum + half_diff, angles[..., third])
    if not symmetric:
        angles[..., third] *= sign
        angles[..., 1] -= 0.5 * math.pi
    angles[angles < -math.pi] += 2.0 * math.pi
    angles[angles > math.pi] -= 2.0 * math.pi
    return angles
