"""Plain-Python fast paths of :class:`~.chain.Chain` for one float64 pose (the control loop's
hot path): the same answers as the numpy batch code, without its per-call overhead.
"""

from __future__ import annotations

import math

import numpy as np

from .solve import FIX_TOL, LOCK_TOL, PY, choose_one, solve_aim, solve_orientation

_F64 = np.dtype(np.float64)

class FastPaths:
    """Single-sample forward / inverse / point of a chain (a mixin on its solvers)."""

    def _forward_single(self, thetas: list) -> tuple:
        """forward() for one pose in plain Python floats (the control loop's hot path)."""
        x = y = z = 0.0
        w = 1.0
        for (ax, ay, az), theta in zip(self._axes_py, thetas):
            h = 0.5 * theta
            sh = math.sin(h)
            bx, by, bz, bw = ax * sh, ay * sh, az * sh, math.cos(h)
            x, y, z, w = (w * bx + x * bw + y * bz - z * by, w * by - x * bz + y * bw + z * bx,
                          w * bz + x * by - y * bx + z * bw, w * bw - x * bx - y * by - z * bz)
        if not self._payload_is_identity:
            bx, by, bz, bw = self._payload_py
            x, y, z, w = (w * bx + x * bw + y * bz - z * by, w * by - x * bz + y * bw + z * bx,
                          w * bz + x * by - y * bx + z * bw, w * bw - x * bx - y * by - z * bz)
        return x, y, z, w

    def forward_floats(self, angles) -> tuple:
        """forward() of one pose (``angles`` (n,) rad) as a tuple (x, y, z, w) of plain
        floats: the same bits, without building an array (the control loop's hot path)."""
        if type(angles) is np.ndarray and angles.shape == (self.n,) and angles.dtype is _F64:
            thetas = angles.tolist()
            if math.isfinite(sum(thetas)):
                return self._forward_single(thetas)
        return tuple(self.forward(angles).tolist())  # validated (and explained) by forward

    def _fast_near(self, near):
        if near is None:
            return self._zero
        if type(near) is np.ndarray and near.shape == (self.n,) and near.dtype is _F64:
            values = near.tolist()
        elif isinstance(near, (tuple, list)) and len(near) == self.n:
            values = [float(v) for v in near]
        else:
            return None
        return values if math.isfinite(sum(values)) else None

    def _fast_finish(self, cands, near, max_jump):
        best = choose_one(cands, near, self._lo_list, self._hi_list)
        if best is None:
            return None
        if max_jump is not None:
            for b, v in zip(best, near):
                if abs(b - v) > max_jump:
                    return None  # maybe a forced jump: the batch path decides and explains
        return best

    def inverse_floats(self, q, near=None, max_jump: float | None = None) -> list:
        """inverse() of one orientation ``q`` (x, y, z, w, base frame), policy "error", as a
        list of plain floats (rad): the same bits, without building an array (the control
        loop's hot path)."""
        fast = self._fast_inverse(q, near, max_jump)
        return fast if fast is not None else self.inverse(q, near, max_jump=max_jump).tolist()

    def _fast_inverse(self, q, near, max_jump):
        """One quaternion (a float64 array (4,), or a tuple or list of 4 floats or numpy
        float64 scalars, as the control loop's plain-Python math makes them): the angles as
        a list of floats; None hands over to the batch path (lock, limits, anything else)."""
        kind = type(q)
        if kind is np.ndarray:
            if q.shape != (4,) or q.dtype is not _F64:
                return None
            x, y, z, w = q.tolist()
        elif (kind is tuple or kind is list) and len(q) == 4:
            x, y, z, w = q
            if not (type(x) is float and type(y) is float and type(z) is float and type(w) is float):
                if not (isinstance(x, float) and isinstance(y, float) and isinstance(z, float)
                        and isinstance(w, float)):
                    return None
                x, y, z, w = float(x), float(y), float(z), float(w)  # numpy float64 scalars too
        else:
            return None
        if not (math.isfinite(x + y + z + w) and x * x + y * y + z * z + w * w > 1e-300):
            return None
        near_v = self._fast_near(near)
        if near_v is None:
            return None
        if self.n == 3:
            c, wp, wq, yp, yq = self._forms.single(x, y, z, w)
            ok, s2, cands = solve_orientation(self._aim, self._rev, c, wp, wq, yp, yq, PY)
            if not ok or s2 < FIX_TOL ** 2:
                return None
        else:
            c, tp, tq = self._forms.single(x, y, z, w)
            ok, s2, cands = solve_aim(self._aim, c, tp, tq, PY)
            if not ok or s2 < LOCK_TOL ** 2:
                return None
        return self._fast_finish(cands, near_v, max_jump)

    def _fast_point(self, direction, near, max_jump):
        if type(direction) is not np.ndarray or direction.shape != (3,) or direction.dtype is not _F64:
            return None
        x, y, z = direction.tolist()
        n2 = x * x + y * y + z * z
        near_v = self._fast_near(near)
        if not (math.isfinite(n2) and n2 > 1e-300) or near_v is None:
            return None
        k = 1.0 / math.sqrt(n2)
        c, tp, tq = (k * (e0 * x + e1 * y + e2 * z) for e0, e1, e2 in self._aim.frame)
        ok, s2, cands = solve_aim(self._aim, c, tp, tq, PY)
        if not ok or s2 < LOCK_TOL ** 2:
            return None
        return self._fast_finish(cands, near_v, max_jump)
