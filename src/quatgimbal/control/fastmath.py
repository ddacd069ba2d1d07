"""Plain-Python single-pose math for the control loop's hot path (a 500 Hz tick has tens of
microseconds; numpy's per-call overhead on 4-element arrays is most of that): the core's
plain-float quaternions (``qmul``, ``qconj``, ``qrot``, ``heading``; see
:mod:`quatgimbal.quaternion._plain`), sequences as floats, and the 3-axis joint rates.
"""

from __future__ import annotations

import math

from ..quaternion._plain import heading, qconj, qmul, qrot  # noqa: F401 (the loop's names for them)


def floats(v):
    """``v`` as a sequence of plain floats: a tuple or list as it is, an array's ``tolist()``,
    any other iterable as a list."""
    kind = type(v)
    if kind is tuple or kind is list:
        return v
    return v.tolist() if hasattr(v, "tolist") else list(v)


def joint_rates3(axes, angles, omega, min_det: float):
    """Joint rates (rad/s, a tuple of floats) of a 3-axis chain making the payload turn at
    ``omega`` (rad/s, base frame) at ``angles``: the 3x3 Jacobian (each joint's axis in the
    base frame) solved by Cramer's rule; None where ``|det| < min_det`` (near gimbal lock:
    the caller falls back to damped least squares)."""
    (a1, a2, a3), (t1, t2, _) = axes, angles
    h1, h2 = 0.5 * t1, 0.5 * t2
    s1, s2 = math.sin(h1), math.sin(h2)
    r1 = (a1[0] * s1, a1[1] * s1, a1[2] * s1, math.cos(h1))
    r12 = qmul(r1, (a2[0] * s2, a2[1] * s2, a2[2] * s2, math.cos(h2)))
    c1, c2, c3 = a1, qrot(r1, a2), qrot(r12, a3)
    det = _det3(c1, c2, c3)
    if abs(det) < min_det:
        return None
    wx, wy, wz = omega
    o = (wx, wy, wz)
    return (_det3(o, c2, c3) / det, _det3(c1, o, c3) / det, _det3(c1, c2, o) / det)


def _det3(u, v, w) -> float:
    """The determinant of the 3x3 matrix with columns u, v, w."""
    return u[0] * (v[1] * w[2] - v[2] * w[1]) - v[0] * (u[1] * w[2] - u[2] * w[1]) + w[0] * (u[1] * v[2] - u[2] * v[1])
