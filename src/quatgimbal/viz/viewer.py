"""MuJoCo's passive viewer on a simulated run: the display check and the target frame.

The viewer itself is the simulator's (``SimGimbal(cfg, viewer=True, realtime=True)``:
``mujoco.viewer.launch_passive`` and ``sync()`` about 60 times a second while the run is
paced to the wall clock). :class:`TargetFrameDrawer` is a control-loop observer that draws
the commanded camera frame (x red, y green, z blue arrows at the payload) into the viewer's
user scene, points the viewer's camera at the gimbal, and stops the run when the window
is closed.
"""

from __future__ import annotations

import os

import numpy as np

from .. import quaternion as quat
from ..errors import BackendError

AXIS_COLORS = ((0.9, 0.1, 0.1, 1.0), (0.1, 0.8, 0.1, 1.0), (0.1, 0.3, 0.95, 1.0))
ARROW_LENGTH = 0.15  # m: well out of the camera body
ARROW_WIDTH = 0.006  # m
CAMERA_VIEW = (0.6, 150.0, -20.0)  # the viewer's camera: distance (m), azimuth, elevation (deg)


def has_display() -> bool:
    """True where a window can open (an X11 or Wayland display is set)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def check_display(what: str = "--viewer") -> None:
    """Refuse a run that needs a window where there is no display (one clear line)."""
    if not has_display():
        raise BackendError(f"{what}: no display here (DISPLAY and WAYLAND_DISPLAY are not set), so MuJoCo's "
                           f"viewer cannot open; run without {what}, or record it with --rerun FILE.rrd")


def draw_frame(scene, origin, rotation, length: float = ARROW_LENGTH, width: float = ARROW_WIDTH,
               first: int = 0) -> int:
    """Put three arrows (the columns of ``rotation``, a 3x3 world matrix) from ``origin``
    (m, world) into the MjvScene ``scene``, from geom slot ``first``; sets ``scene.ngeom``
    and returns it."""
    import mujoco

    origin = np.asarray(origin, dtype=np.float64)
    rotation = np.asarray(rotation, dtype=np.float64)
    if scene.maxgeom < first + 3:
        raise ValueError(f"draw_frame: the scene holds {scene.maxgeom} geoms, {first + 3} needed")
    for axis in range(3):
        geom = scene.geoms[first + axis]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                            np.array(AXIS_COLORS[axis], dtype=np.float32))
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, width, origin,
                             origin + length * rotation[:, axis])
    scene.ngeom = first + 3
    return scene.ngeom


class TargetFrameDrawer:
    """Control-loop observer (``f(t, state, cmd)``) for a ``SimGimbal`` opened with a viewer:
    draws the camera frame of the command (forward kinematics of ``cmd``: the target one
    tick ahead wherever it is reachable) at the payload, in the moving base's frame.
    Raises KeyboardInterrupt when the viewer window is closed, so the run stops as on
    Ctrl-C (the exit torque policy applies, the record is closed)."""

    def __init__(self, gimbal, chain):
        viewer = gimbal.viewer
        if viewer is None:
            raise BackendError("TargetFrameDrawer: this simulated gimbal has no viewer open")
        self.viewer = viewer
        self.chain = chain
        self._data = gimbal.data
        self._base = gimbal.gimbal_model.base_body
        self._payload = gimbal.gimbal_model.payload_body
        with viewer.lock():  # look at the gimbal, not at the middle of the scene
            viewer.cam.lookat[:] = self._data.xpos[self._payload]
            viewer.cam.distance, viewer.cam.azimuth, viewer.cam.elevation = CAMERA_VIEW

    def __call__(self, t, state, cmd) -> None:
        if not self.viewer.is_running():
            raise KeyboardInterrupt("the viewer window was closed")
        self.draw(self.chain.forward(np.asarray(cmd, dtype=np.float64)))

    def draw(self, q_in_base) -> None:
        """Draw the frame ``q_in_base`` (x, y, z, w; camera in the base frame)."""
        d = self._data
        base_rot = d.xmat[self._base].reshape(3, 3)
        rotation = base_rot @ quat.to_matrix(q_in_base)
        with self.viewer.lock():
            draw_frame(self.viewer.user_scn, d.xpos[self._payload], rotation)
