"""Kinematics of 2- and 3-axis revolute gimbals (see :mod:`.chain` for the conventions).

* :mod:`.chain` — :class:`Chain`: validation, forward, inverse, pointing;
* :mod:`.solve` — the closed-form solutions (Davenport angles, aiming) the chain picks from;
* :mod:`.jacobian` — angular velocity <-> joint rates, distance to gimbal lock;
* :mod:`.limits` — joint-limit policies and :class:`ClampReport`;
* :mod:`.fast` — plain-Python single-pose paths for the control loop.
"""

from .chain import Chain
from .limits import POLICIES, ClampReport

__all__ = ["Chain", "ClampReport", "POLICIES"]
