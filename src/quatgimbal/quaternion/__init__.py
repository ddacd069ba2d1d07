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

from ._algebra import conjugate, identity, inverse, multiply, norm, normalize, rotate
from ._axis import exp, from_axis_angle, from_rotvec, from_two_vectors, log, to_axis_angle, to_rotvec
from ._convert import from_euler, from_matrix, from_wxyz, to_euler, to_euler_floats, to_matrix, to_wxyz
from ._interp import angle_between, canonical, make_continuous, slerp
from ._scalar import MATRIX_ATOL  # noqa: F401 (public: from_matrix's default tolerance)

__all__ = [
    "identity", "multiply", "conjugate", "inverse", "norm", "normalize", "rotate",
    "from_two_vectors", "from_axis_angle", "to_axis_angle", "from_rotvec", "to_rotvec",
    "exp", "log", "to_matrix", "from_matrix", "from_euler", "to_euler", "to_euler_floats", "slerp",
    "angle_between", "canonical", "make_continuous", "from_wxyz", "to_wxyz",
]
