"""The MuJoCo twin of a gimbal: models under ``sim/``, configured from the gimbal config.

* :mod:`.model`: load an MJCF scene and make it match a ``GimbalConfig`` (axes, limits,
  servo gains from :mod:`quatgimbal.servo`, payload mass and imbalance).
* :mod:`.backend`: :class:`~.backend.SimGimbal`, the ``Gimbal`` interface on the model.
* :mod:`.render`: offscreen frames (payload camera and an outside view) for videos.

Importing this package imports no MuJoCo. Without a display it selects MuJoCo's EGL
offscreen backend (``MUJOCO_GL=egl``) unless ``MUJOCO_GL`` is already set: MuJoCo reads
the variable once, when it is first imported.
"""

import os

if "MUJOCO_GL" not in os.environ and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    os.environ["MUJOCO_GL"] = "egl"
