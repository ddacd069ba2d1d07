"""Plain-Python single-pose math for the control loop's hot path (a 500 Hz tick has tens of
microseconds; numpy's per-call overhead on 4-element arrays is most of that).

Quaternions are tuples (x, y, z, w), scalar last, Hamilton product, as everywhere in the
project; results agree with :mod:`quatgimbal.quaternion` to rounding (tested). Inputs may
also be float64 arrays (a sensor's reading): they are read as plain floats first, since
arithmetic on numpy scalars costs about ten times more (the results are the same bits).
"""

from __future__ import annotations

import math

import numpy as np


def floats(v):
    """``v`` as a sequence of plain floats: a tuple or list as it is, an array's ``tolist()``,
    any other iterable as a list."""
    kind = type(v)
    if kind is tuple or kind is list:
        return v
    return v.tolist() if hasattr(v, "tolist") else list(v)


def qmul(p, q) -> tuple:
    """p ⊗ q."""
    px, py, pz, pw = p.tolist() if type(p) is np.ndarray else p
    qx, qy, qz, qw = q.tolist() if type(q) is np.ndarray else q
    return (pw * qx + px * qw + py * qz - pz * qy, pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw, pw * qw - px * qx - py * qy - pz * qz)


def qconj(q) -> tuple:
    """The conjugate of ``q`` (the inverse of a unit quaternion)."""
    x, y, z, w = q.tolist() if type(q) is np.ndarray else q
    return (-x, -y, -z, w)


def qrot(q, v) -> tuple:
    """``v`` (3,) turned by unit ``q``."""
    x, y, z, w = q.tolist() if type(q) is np.ndarray else q
    vx, vy, vz = v.tolist() if type(v) is np.ndarray else v
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return (vx + w * tx + y * tz - z * ty, vy + w * ty + z * tx - x * tz, vz + w * tz + x * ty - y * tx)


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
