"""Explicit frame mappings from a log's frame to the gimbal base convention.

A log frame is written ``"BODY->WORLD"``: the quaternion gives the orientation of the
BODY frame in the WORLD frame (maps body coordinates to world coordinates). Each side is
three axis letters, right-handed:

- body letters: F/B (forward/back), L/R (left/right), U/D (up/down), e.g. ``FRD``
  (PX4, ArduPilot), ``FLU`` (ROS REP-103), ``RFU`` (a phone: x right, y top, z out of
  the screen);
- world letters: N/S, E/W, U/D, e.g. ``NED``, ``ENU``, ``NWU``.

Plus ``"gimbal-base"`` (already in the gimbal's convention: ``quatgimbal``'s own run.csv)
and ``"unknown"`` (must be declared before replay).

The rule (``to_gimbal_base``): the replayed quaternion is the orientation of an FLU body
(x forward, y left, z up, the gimbal payload convention) in a z-up world whose x axis is
the gimbal base's x (forward):

    q_gimbal = W ⊗ q_log ⊗ B* ⊗ mount*

with B the rotation taking body coordinates to FLU (FRD -> FLU: 180° about x) and W the
rotation taking world coordinates to the target world. The target world is

- ``world="native"`` (default): keep the log world's first horizontal axis as x, z up,
  y = z × x: NED -> NWU (180° about x: x north, y west, z up), NWU -> NWU, ENU -> ENU
  (unchanged: x east, y north, z up). So a drone's heading 0 (north) faces the gimbal's
  x, while a ROS robot's yaw 0 is east; headings of NED and ENU logs differ by 90°;
- ``world="NWU"`` (or any z-up letters such as ``"ENU"``): every log in that world, so
  x = north for all sources.

Consequences: a NED yaw of +90° (nose east, clockwise seen from above) becomes a yaw of
-90° about the gimbal's z (up), i.e. turned to the right; pitch up stays pitch up
(positive NED pitch = nose up = negative rotation about the gimbal's y (left)).
With ``tare="yaw"`` (see ``prepare``) the heading reference no longer matters.

``mount`` (x, y, z, w) is the orientation of the logged (FLU-mapped) sensor body in the
payload frame you want to replay, e.g. an IMU mounted upside down is 180° about x; it is
removed on the right.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import quaternion as quat
from ..errors import ConfigError

GIMBAL_BASE = "gimbal-base"
UNKNOWN = "unknown"
#: body letters as vectors in FLU
BODY_AXES = {"F": (1, 0, 0), "B": (-1, 0, 0), "L": (0, 1, 0), "R": (0, -1, 0), "U": (0, 0, 1), "D": (0, 0, -1)}
#: world letters as vectors in NWU
WORLD_AXES = {"N": (1, 0, 0), "S": (-1, 0, 0), "W": (0, 1, 0), "E": (0, -1, 0), "U": (0, 0, 1), "D": (0, 0, -1)}


def _axes(letters: str, table: dict, what: str, frame: str) -> np.ndarray:
    """Matrix whose columns are the letters' unit vectors; checks right-handedness."""
    if len(letters) != 3 or any(c not in table for c in letters):
        raise ConfigError(f"frame {frame!r}: {what} {letters!r} must be three of {''.join(table)}")
    m = np.array([table[c] for c in letters], dtype=np.float64).T
    det = np.linalg.det(m)
    if abs(det) < 0.5:
        raise ConfigError(f"frame {frame!r}: {what} {letters!r} repeats an axis")
    if det < 0:
        raise ConfigError(f"frame {frame!r}: {what} {letters!r} is left-handed; quatgimbal frames are right-handed")
    return m


def parse_frame(frame: str) -> tuple[str, str] | str:
    """Validate a frame name: ``(body, world)`` letters, or ``"gimbal-base"`` / ``"unknown"``.
    ``BODY:WORLD`` is the same as ``BODY->WORLD`` (no quotes needed in a shell, where an
    unquoted ``>`` redirects)."""
    if frame in (GIMBAL_BASE, UNKNOWN):
        return frame
    separator = "->" if isinstance(frame, str) and "->" in frame else ":"
    if not isinstance(frame, str) or frame.count(separator) != 1:
        raise ConfigError(f"frame {frame!r}: expected 'BODY->WORLD' (or BODY:WORLD) such as 'FRD->NED' or "
                          f"'FLU->ENU', or {GIMBAL_BASE!r}")
    body, world = (s.strip().upper() for s in frame.split(separator))
    _axes(body, BODY_AXES, "body", frame)
    _axes(world, WORLD_AXES, "world", frame)
    return body, world


def canonical_frame(frame: str) -> str:
    """``frame`` as the project writes it: ``"FRD:NED"`` -> ``"FRD->NED"`` (checked)."""
    parsed = parse_frame(frame)
    return parsed if isinstance(parsed, str) else "->".join(parsed)


def native_world(world: str) -> str:
    """The z-up world keeping ``world``'s first horizontal axis as x: NED -> NWU, ENU -> ENU."""
    x = next(c for c in world if c not in "UD")
    xv = np.array(WORLD_AXES[x])
    yv = np.cross((0, 0, 1), xv)
    y = next(c for c, v in WORLD_AXES.items() if np.array_equal(v, yv))
    return x + y + "U"


def product_matrix(left, right=None) -> np.ndarray:
    """The 4x4 matrix ``M`` with ``left ⊗ q ⊗ right == q @ M.T`` (quaternion products are
    linear in ``q``): one matrix product maps a whole log."""
    basis = np.eye(4)
    m = quat.multiply(np.asarray(left, dtype=np.float64), basis)
    if right is not None:
        m = quat.multiply(m, np.asarray(right, dtype=np.float64))
    return np.ascontiguousarray(m.T)


@dataclass(frozen=True)
class FrameMap:
    """``q_gimbal = world ⊗ q ⊗ body*``: rotations (x, y, z, w) taking the log's world and
    body coordinates to the target world's and FLU coordinates."""

    source: str
    target_world: str
    world: np.ndarray
    body: np.ndarray

    def matrix(self, mount=None) -> np.ndarray:
        """4x4 ``M`` with ``q_gimbal = q @ M.T`` (``mount`` as in ``to_gimbal_base``)."""
        right = quat.conjugate(self.body)
        if mount is not None:
            right = quat.multiply(right, quat.conjugate(quat.normalize(np.asarray(mount, dtype=np.float64))))
        return product_matrix(self.world, right)

    def apply(self, q: np.ndarray, mount=None) -> np.ndarray:
        """Map quaternions (..., 4) of the log frame to the gimbal base convention."""
        return np.asarray(q, dtype=np.float64) @ self.matrix(mount).T


def frame_map(frame: str, world: str = "native") -> FrameMap:
    """The ``FrameMap`` of a log ``frame`` into ``world`` (``"native"`` or z-up letters)."""
    parsed = parse_frame(frame)
    identity = quat.identity()
    if parsed == GIMBAL_BASE:
        return FrameMap(frame, GIMBAL_BASE, identity, identity)
    if parsed == UNKNOWN:
        raise ConfigError("frame 'unknown' cannot be mapped: declare the log's frame (e.g. frame='FRD->NED') "
                          "or replay it as is with frame_map='identity'")
    body, src_world = parsed
    target = native_world(src_world) if world == "native" else str(world).upper()
    target_axes = _axes(target, WORLD_AXES, "target world", f"world={world}")
    if target[2] != "U":
        raise ConfigError(f"world={world!r}: the gimbal base is z-up; the third letter must be U")
    # columns: source axes in NWU / FLU; coordinates map through the transposed target axes
    w = quat.from_matrix(target_axes.T @ _axes(src_world, WORLD_AXES, "world", frame))
    b = quat.from_matrix(_axes(body, BODY_AXES, "body", frame))
    return FrameMap(frame, target, w, b)


def to_gimbal_base(q, frame: str, *, world: str = "native", mount=None) -> np.ndarray:
    """Quaternions (..., 4) of a log in ``frame`` expressed in the gimbal base convention
    (see the module doc), with an optional ``mount`` (x, y, z, w) removed on the right."""
    return frame_map(frame, world).apply(q, mount)
