"""Jacobians of a gimbal chain: angular velocity <-> joint rates, and the distance to gimbal lock.

Angular velocities in the base frame (rad/s), joint rates in rad/s, angles in rad.
"""

from __future__ import annotations

import math

import numpy as np

from .. import quaternion as Q
from ..quaternion._plain import qrot
from ..errors import SingularityError

class Rates:
    """The rate kinematics of :class:`~.chain.Chain` (a mixin on its axes)."""

    def singularity_distance(self, angles) -> np.ndarray:
        """How far (...) the pose ``angles`` (..., n) is from a singularity, in [0, 1].

        ``|det[a1, a2', x']|`` with the joint axes and, for 3-axis chains, x' = the inner
        axis, for 2-axis chains x' = the forward axis, all as unit vectors in the base
        frame. 1 for mutually orthogonal vectors, 0 at gimbal lock (outer and inner axis,
        or outer axis and pointing direction, aligned) where the two solutions meet. It
        depends on the middle angle only: ``|cos θ2|`` for Z-X-Y gimbals and pan-tilts.
        For 3-axis chains it is the product of the Jacobian's singular values.
        """
        angles = self._as_angles(angles)
        return np.abs(self._aim.jacobian_det(angles[..., 1]))

    def jacobian(self, angles) -> np.ndarray:
        """(..., 3, n): column i is joint i's unit axis in the base frame, so that the
        payload's angular velocity (base frame, rad/s) is ``jacobian(angles) @ rates``."""
        angles = self._as_angles(angles)
        thetas = angles.tolist() if angles.ndim == 1 else [angles[..., i] for i in range(self.n)]
        cols = [np.broadcast_to(self.axes[0], angles.shape[:-1] + (3,))]
        q = Q.from_axis_angle(self.axes[0], thetas[0])
        cols.append(Q.rotate(q, self.axes[1]))
        if self.n == 3:
            q = Q.multiply(q, Q.from_axis_angle(self.axes[1], thetas[1]))
            cols.append(Q.rotate(q, self.axes[2]))
        return np.stack(cols, axis=-1)

    def angular_velocity(self, angles, rates) -> np.ndarray:
        """Payload angular velocity (..., 3) in the base frame (rad/s) for joint rates (..., n)."""
        rates = self._as_batch(rates, self.n, "rates")
        return np.einsum("...ij,...j->...i", self.jacobian(angles), rates)

    def joint_rates(self, angles, omega, least_squares: bool = False, damping: float = 0.05,
                    singular_tol: float = 1e-6) -> np.ndarray:
        """Joint rates (..., n) rad/s making the payload angular velocity ``omega`` (..., 3)
        (base frame, rad/s) at ``angles`` (..., n).

        3-axis: solves ``jacobian(angles) @ rates = omega`` exactly. 2-axis: the gimbal
        cannot twist about its forward axis, so this is least squares by nature: the rates
        that move the forward axis as ``omega`` would (the component of ``omega`` along
        the forward axis is dropped; exact whenever ``omega`` is reachable).

        Where ``singularity_distance(angles) < singular_tol`` the answer does not exist or
        is unbounded: ``SingularityError``, unless ``least_squares=True``, which returns
        damped least squares ``Σ σᵢ/(σᵢ² + λᵢ²) vᵢ uᵢᵀ omega`` over the singular values σᵢ
        of the (projected) Jacobian, with ``λᵢ² = max(damping² − σᵢ², 0)``: exact where
        every σᵢ ≥ ``damping``, continuous, and each rate component bounded by
        ``|omega| / damping`` near the singularity (the unreachable part of ``omega`` is
        dropped rather than amplified).
        """
        angles = self._as_angles(angles)
        omega = self._as_batch(omega, 3, "omega")
        if self.n == 2 and angles.ndim == 1 and omega.ndim == 1:  # the control loop's case: no numpy
            rates = self._rates2_well_conditioned(angles.tolist(), omega.tolist(), damping * damping)
            if rates is not None:
                return rates
        jac = self.jacobian(angles)
        if self.n == 3 and angles.ndim == 1 and omega.ndim == 1:
            rates = _solve3_well_conditioned(jac, omega, max(singular_tol, 3.0 * damping if least_squares else 0.0))
            if rates is not None:
                return rates
        if not least_squares:
            dist = np.broadcast_to(self.singularity_distance(angles), np.broadcast_shapes(
                angles.shape[:-1], omega.shape[:-1]))
            bad = np.flatnonzero(dist.reshape(-1) < singular_tol)
            if bad.size:
                raise SingularityError(self._singular_message(angles, dist, bad[0], singular_tol))
        if self.n == 2:
            d = self.forward_direction(angles)
            jac = jac - d[..., :, None] * np.einsum("...i,...ij->...j", d, jac)[..., None, :]
        u, s, vt = np.linalg.svd(jac, full_matrices=False)
        lam2 = np.maximum(damping * damping - s * s, 0.0) if least_squares else 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            gain = np.where(s > 0.0, s / (s * s + lam2), 0.0)
        coords = np.einsum("...ij,...i->...j", u, omega) * gain
        return np.einsum("...ji,...j->...i", vt, coords)

    def _rates2_well_conditioned(self, thetas: list, omega: list, min_eigenvalue: float):
        """The 2-axis least-squares rates for one pose in plain Python, or None when the
        projected Jacobian's smallest singular value² is below ``min_eigenvalue`` (then
        the damping may act: the SVD path decides).

        The columns ``p_i = c_i − d (d·c_i)`` (joint axes in the base frame with the
        forward axis ``d`` projected out) give the normal equations ``G r = b`` with
        ``G = [p_i·p_j]`` and ``b = [p_i·ω]`` (``p_i ⊥ d``, so the dropped twist does not
        enter); ``G``'s smallest eigenvalue is the smallest singular value², so above
        ``damping²`` this is exactly what the damped SVD formula gives.
        """
        a1, a2 = self._axes_py
        h = 0.5 * thetas[0]
        sh = math.sin(h)
        c2 = qrot((a1[0] * sh, a1[1] * sh, a1[2] * sh, math.cos(h)), a2)  # joint 2's axis in the base
        d = qrot(self._forward_single(thetas), self._forward_axis_py)
        p1, p2 = _minus_along(a1, d), _minus_along(c2, d)
        g11, g12, g22 = _dot(p1, p1), _dot(p1, p2), _dot(p2, p2)
        if not 0.5 * (g11 + g22 - math.hypot(g11 - g22, 2.0 * g12)) >= min_eigenvalue:
            return None
        b1, b2 = _dot(p1, omega), _dot(p2, omega)
        det = g11 * g22 - g12 * g12
        return np.array(((g22 * b1 - g12 * b2) / det, (g11 * b2 - g12 * b1) / det))


def _dot(u, v) -> float:
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _minus_along(c, d) -> tuple:
    """``c`` without its component along the unit vector ``d``."""
    k = _dot(c, d)
    return (c[0] - k * d[0], c[1] - k * d[1], c[2] - k * d[2])


def _solve3_well_conditioned(jac, omega, min_det: float):
    """Cramer's rule for one 3x3 Jacobian whose |det| >= ``min_det``, else None.

    The columns are unit vectors, so the largest singular value is at most sqrt(3) and
    the smallest at least |det| / 3: with ``min_det = 3 * damping`` every singular value
    is >= damping and the damped least-squares answer is the exact one. (The single-call
    fast path of ``joint_rates``: no SVD.)
    """
    (a, b, c), (d, e, f), (g, h, i) = jac.tolist()
    co0, co1, co2 = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * co0 + b * co1 + c * co2
    if not abs(det) >= min_det:
        return None
    x, y, z = omega.tolist()
    return np.array((
        (x * co0 + y * (c * h - b * i) + z * (b * f - c * e)) / det,
        (x * co1 + y * (a * i - c * g) + z * (c * d - a * f)) / det,
        (x * co2 + y * (b * g - a * h) + z * (a * e - b * d)) / det))
