"""One quaternion in plain Python floats, for hot paths (a 500 Hz control tick, a solver's
inner loop): numpy's per-call overhead on 4-element arrays is most of what these cost.

Quaternions are (x, y, z, w), scalar last, Hamilton product, as everywhere in the project;
results agree with the public functions to rounding (tested). Inputs may be tuples, lists
or float64 arrays (a sensor's reading): an array is read as plain floats first, since
arithmetic on numpy scalars costs about ten times more (the results are the same bits).
No validation: callers pass finite unit quaternions.
"""

from __future__ import annotations

import math

import numpy as np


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
    """``v`` (3,) turned by unit ``q``: q v q*."""
    x, y, z, w = q.tolist() if type(q) is np.ndarray else q
    vx, vy, vz = v.tolist() if type(v) is np.ndarray else v
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return (vx + w * tx + y * tz - z * ty, vy + w * ty + z * tx - x * tz, vz + w * tz + x * ty - y * tx)


def heading(q) -> float:
    """The heading (rad) of ``q`` in a z-up frame: the ZYX yaw, the angle of the rotated
    x axis about z from x, counterclockwise (``to_euler(q, "ZYX")[0]`` for a unit ``q``)."""
    x, y, z, w = q.tolist() if type(q) is np.ndarray else map(float, q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
