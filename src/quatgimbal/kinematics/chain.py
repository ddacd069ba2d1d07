"""Kinematics of 2- and 3-axis revolute gimbals: forward, inverse, pointing, rates.

Conventions
-----------
* Joints are listed outer (mounted on the base) to inner (carrying the payload). Each
  joint's ``axis`` is a unit vector in its parent's frame at zero angles; at zero angles
  every joint frame coincides with the base frame (x forward, y left, z up).
* The payload orientation in the base frame (scalar-last quaternion, Hamilton product) is

      q = exp(θ1 a1 / 2) exp(θ2 a2 / 2) [exp(θ3 a3 / 2)] · payload_rotation

  so a vector in payload coordinates maps to base coordinates by ``rotate(q, v)``.
* Angles in radians, rates in rad/s, angular velocities in the base frame in rad/s.

3-axis chains (axes meeting at a point, consecutive axes not parallel, otherwise
arbitrary) match any orientation in their workspace with up to two solutions (Davenport
angles); every joint angle may also be shifted by 2π. ``inverse`` returns the solution
nearest ``near`` that lies inside the joint limits. 2-axis chains (pan-tilt) can only aim
the payload's forward axis: ``inverse`` aims the forward axis of ``q``, and
``residual(q, angles)`` is the twist left over.

Singularities: where the two solutions meet — gimbal lock, when the outer axis and the
inner axis (3-axis) or the pointing direction (2-axis) align — the outer angle is kept
from ``near`` and the inner joint takes the rest, so solutions stay continuous.
``singularity_distance(angles)`` measures how close a pose is (0 at lock).

Reachability: angles outside a joint's limits raise ``ReachabilityError`` (naming the
joint, the angle needed and the limit) unless ``policy="clamp"``, which returns the
clamped angles together with a ``ClampReport``. Nothing is clamped silently.
"""

from __future__ import annotations

import math

import numpy as np

from .. import quaternion as Q
from ..errors import ReachabilityError
from .fast import FastPaths
from .jacobian import Rates
from .limits import POLICIES, ClampReport, LimitPolicy, _deg
from .solve import (
    FIX_TOL, LOCK_TOL, NP, Aim, Choice, Forms, dot,
    rodrigues, solve_aim, solve_orientation, wrap,
)

__all__ = ["Chain", "ClampReport", "POLICIES"]

_F64 = np.dtype(np.float64)
#: samples solved per chunk: large enough to amortise Python overhead, small enough that
#: the temporaries stay in cache (about 1.6x faster than whole 1e5 batches)
CHUNK = 16384


def _chunks(count: int):
    return [slice(start, min(start + CHUNK, count)) for start in range(0, count, CHUNK)]


def _raise_at(name: str, bad: np.ndarray, what: str):
    index = tuple(int(i) for i in np.argwhere(bad)[0]) if bad.ndim else ()
    raise ValueError(f"{name}{list(index) if index else ''}: {what}")


class Chain(LimitPolicy, Rates, FastPaths):
    """A serial chain of 2 or 3 revolute joints with a fixed payload frame.

    ``axes`` (n, 3): unit joint axes, outer first, each in its parent's frame at zero
    angles; consecutive axes must not be parallel. ``limits`` (n, 2) rad, None = no
    limits. ``payload_rotation`` (x, y, z, w): payload frame in the last joint's frame.
    ``forward`` (3,): the payload's forward (viewing) axis in payload coordinates.
    ``max_rates`` (rad/s), ``max_accels`` (rad/s²) and ``max_jerks`` (rad/s³) are carried
    for the trajectory layer (default: unlimited).
    """

    def __init__(self, axes, limits=None, payload_rotation=(0.0, 0.0, 0.0, 1.0),
                 forward=(1.0, 0.0, 0.0), names=None, max_rates=None, max_accels=None, max_jerks=None):
        axes = np.array(axes, dtype=float)
        if axes.ndim != 2 or axes.shape[0] not in (2, 3) or axes.shape[1] != 3:
            raise ValueError(f"axes: expected shape (2, 3) or (3, 3), got {axes.shape}")
        n = len(axes)
        lengths = np.linalg.norm(axes, axis=1)
        if np.any(np.abs(lengths - 1.0) > 1e-6):
            raise ValueError(f"axes: expected unit vectors, got norms {lengths.tolist()}")
        axes /= lengths[:, None]
        for i in range(1, n):
            if np.linalg.norm(np.cross(axes[i - 1], axes[i])) < 1e-6:
                raise ValueError(f"axes[{i}] {axes[i].tolist()} is parallel to axes[{i - 1}]; "
                                 f"consecutive joint axes must differ")
        self.n = n
        self.axes = axes
        self.names = tuple(names) if names is not None else tuple(f"joint{i}" for i in range(n))
        if len(self.names) != n:
            raise ValueError(f"names: expected {n} names, got {len(self.names)}")
        self.limits = self._per_joint(limits, "limits", (n, 2), [-math.inf, math.inf])
        if np.any(self.limits[:, 0] >= self.limits[:, 1]):
            raise ValueError(f"limits: expected [min, max] with min < max, got {self.limits.tolist()}")
        self.max_rates = self._per_joint(max_rates, "max_rates", (n,), math.inf)
        self.max_accels = self._per_joint(max_accels, "max_accels", (n,), math.inf)
        self.max_jerks = self._per_joint(max_jerks, "max_jerks", (n,), math.inf)
        self.payload_rotation = Q.normalize(np.array(payload_rotation, dtype=float))
        self.forward_axis = np.array(forward, dtype=float) / np.linalg.norm(forward)
        self._payload_is_identity = bool(np.allclose(self.payload_rotation, [0, 0, 0, 1], rtol=0, atol=1e-15))
        self._axes_py = [tuple(a) for a in self.axes.tolist()]
        self._payload_py = tuple(self.payload_rotation.tolist())
        self._forward_axis_py = tuple(self.forward_axis.tolist())
        #: the forward axis in the last joint's frame (= in the base frame at zero angles)
        self._forward_base = Q.rotate(self.payload_rotation, self.forward_axis)
        self._lo, self._hi = self.limits[:, 0], self.limits[:, 1]
        self._lo_list, self._hi_list = self._lo.tolist(), self._hi.tolist()
        self._zero = [0.0] * n
        self._setup_solvers()
        for array in (self.axes, self.limits, self.max_rates, self.max_accels, self.payload_rotation,
                      self.forward_axis):
            array.flags.writeable = False  # the solvers hold derived constants

    @staticmethod
    def _per_joint(value, name, shape, default):
        if value is None:
            return np.broadcast_to(np.array(default, dtype=float), shape).copy()
        arr = np.array(value, dtype=float)
        if arr.shape != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
        return arr

    def _setup_solvers(self) -> None:
        a = self.axes
        p_inv = Q.to_matrix(self.payload_rotation).T  # Pᵀ: base-at-zero → payload coordinates
        if self.n == 3:
            self._aim = Aim(a[0], a[1], a[2])
            self._rev = Aim(a[2], a[1], a[0])
            a3p = p_inv @ a[2]
            self._forms = Forms([(a[0], a3p), (self._aim.ep, a3p), (self._aim.eq, a3p),
                                 (a[0], p_inv @ self._rev.ep), (a[0], p_inv @ self._rev.eq)])
            self._aim23 = Aim(a[1], a[2], self._forward_base)  # for point() with θ1 held
        else:
            self._aim = Aim(a[0], a[1], self._forward_base)
            if self._aim.degenerate:
                raise ValueError(f"forward axis {self.forward_axis.tolist()} is parallel to the last "
                                 f"joint's axis {a[1].tolist()}: this pan-tilt cannot aim it")
            f = self.forward_axis
            self._forms = Forms([(a[0], f), (self._aim.ep, f), (self._aim.eq, f)])

    @classmethod
    def from_config(cls, cfg) -> "Chain":
        """The chain of a ``GimbalConfig`` (from ``quatgimbal.config.load``)."""
        joints = cfg.joints
        return cls(axes=[j.axis for j in joints], limits=[j.limits for j in joints],
                   payload_rotation=cfg.payload.rotation, forward=cfg.payload.forward,
                   names=[j.name for j in joints], max_rates=[j.max_rate for j in joints],
                   max_accels=[j.max_accel for j in joints], max_jerks=[j.max_jerk for j in joints])

    def __repr__(self) -> str:
        joints = ", ".join(f"{name}: axis {axis.tolist()}, limits [{_deg(lo)}, {_deg(hi)}]"
                           for name, axis, (lo, hi) in zip(self.names, self.axes, self.limits))
        return f"Chain({joints})"

    # ------------------------------------------------------------------ forward kinematics

    def forward(self, angles) -> np.ndarray:
        """Payload orientation (..., 4) in the base frame for joint angles (..., n) in rad."""
        if type(angles) is np.ndarray and angles.shape == (self.n,) and angles.dtype == np.float64:
            thetas = angles.tolist()  # the control loop's case: validate in plain Python
            if math.isfinite(sum(thetas)):
                return np.array(self._forward_single(thetas))
        angles = self._as_angles(angles)
        if angles.ndim == 1:
            return np.array(self._forward_single(angles.tolist()))
        thetas = [angles[..., i] for i in range(self.n)]
        q = Q.from_axis_angle(self.axes[0], thetas[0])
        for axis, theta in zip(self.axes[1:], thetas[1:]):
            q = Q.multiply(q, Q.from_axis_angle(axis, theta))
        if not self._payload_is_identity:
            q = Q.multiply(q, self.payload_rotation)
        return q


    def forward_direction(self, angles) -> np.ndarray:
        """Unit forward (viewing) axis of the payload (..., 3) in the base frame."""
        return Q.rotate(self.forward(angles), self.forward_axis)

    # ------------------------------------------------------------------ inverse kinematics

    def inverse(self, q, near=None, policy: str = "error", max_jump: float | None = None):
        """Joint angles (..., n) rad for payload orientations ``q`` (..., 4) (base frame).

        3-axis: the exact solution (``forward(angles) == q``). 2-axis: the forward axis of
        ``q`` is aimed; the twist the gimbal cannot make is ``residual(q, angles)``.

        Among the solutions and their 2π-shifted copies the one inside the joint limits
        nearest ``near`` (rad, (n,) or per sample (..., n); default zeros; Euclidean
        distance in joint space) is returned. At gimbal lock the outer angle is
        ``near``'s. ``max_jump`` (rad, optional) declares that ``near`` is the previous
        pose of a continuous motion: if the nearest solution lies outside the limits and
        the nearest one inside is more than ``max_jump`` away (max over joints) from
        ``near``, the limits force a jump — ``policy="error"`` raises, ``"clamp"``
        clamps the nearest solution instead.

        ``policy="error"``: ``ReachabilityError`` when no solution is inside the limits
        (or outside the workspace). ``policy="clamp"``: returns ``(angles, ClampReport)``
        with the offending angles clamped to the limits.
        """
        self._check_policy(policy)
        fast = self._fast_inverse(q, near, max_jump)
        if fast is not None:
            fast = np.array(fast)
            return fast if policy == "error" else (fast, self._nothing_clamped())
        q = self._as_batch(q, 4, "q", nonzero=True)
        batch = q.shape[:-1]
        return self._solve(q.reshape(-1, 4), self._as_near(near, batch), self._candidates, policy, max_jump,
                           batch, "orientation")

    def solutions(self, q, near=None) -> np.ndarray:
        """Both solutions (..., 2, n) for ``q`` (..., 4), each angle wrapped to [−π, π).

        3-axis: each satisfies ``forward(solution) == q``; 2-axis: each aims the forward
        axis of ``q``. Joint limits are ignored; any joint may be shifted by 2π. The two
        coincide at singularities, where the outer angle is ``near``'s (default 0).
        Raises ``ReachabilityError`` for orientations outside the workspace of the axes.
        """
        q = self._as_batch(q, 4, "q", nonzero=True)
        batch = q.shape[:-1]
        qf, near_f = q.reshape(-1, 4), self._as_near(near, batch)
        out = np.empty((len(qf), 2, self.n))
        for rows in _chunks(len(qf)):
            ok, cands, _ = self._candidates(qf[rows], near_f[:, rows], rows.start)
            if not ok.all():
                raise ReachabilityError(self._workspace_message(rows.start + np.flatnonzero(~ok), len(qf),
                                                                "orientation"))
            out[rows] = wrap(cands).transpose(2, 1, 0)
        return out.reshape(batch + (2, self.n))

    def point(self, direction, near=None, policy: str = "error", max_jump: float | None = None):
        """Joint angles (..., n) aiming the payload's forward axis along ``direction`` (..., 3)
        (base frame, any nonzero length).

        2-axis: the closed-form aim (two solutions, nearest ``near`` chosen as in
        ``inverse``). 3-axis: the twist about the forward axis is free; candidates hold
        one joint at its ``near`` angle and solve the other two in closed form (3 × 2
        candidates), and the one nearest ``near`` inside the limits wins (ties go to
        holding the middle joint: with ``near = 0`` a yaw-roll-pitch gimbal keeps its roll
        level). ``policy``, ``max_jump`` and the return value as in ``inverse``. The
        candidates hold joints, so this is not the exact joint-space minimum over the free
        twist, but it is continuous along a path when ``near`` is the previous pose.
        """
        self._check_policy(policy)
        if self.n == 2:
            fast = self._fast_point(direction, near, max_jump)
            if fast is not None:
                fast = np.array(fast)
                return fast if policy == "error" else (fast, self._nothing_clamped())
        d = self._as_batch(direction, 3, "direction", nonzero=True)
        batch = d.shape[:-1]
        df = d.reshape(-1, 3)
        df = df / np.sqrt(dot(df, df))[:, None]
        candidates = self._pointing_candidates if self.n == 2 else self._point3_candidates
        return self._solve(df, self._as_near(near, batch), candidates, policy, max_jump, batch, "direction")

    # ------------------------------------------------------------------ residuals

    def residual(self, q, angles) -> np.ndarray:
        """The rotation still missing from ``forward(angles)`` to ``q``: rotation vector
        (..., 3) rad in payload coordinates (of ``conj(forward(angles)) q``).

        ~0 for an exact 3-axis solution. For a 2-axis chain after ``inverse(q)`` it is
        parallel to the forward axis: ``residual(q, a) @ chain.forward_axis`` is the
        signed twist (rad) about the viewing axis that the gimbal cannot make.
        """
        return Q.to_rotvec(Q.multiply(Q.conjugate(self.forward(angles)), Q.normalize(q)))

    def pointing_error(self, direction, angles) -> np.ndarray:
        """Angle (...) rad between ``direction`` (..., 3) and the forward axis at ``angles``."""
        d = self._as_batch(direction, 3, "direction", nonzero=True)
        f = self.forward_direction(angles)
        return np.arctan2(np.linalg.norm(np.cross(f, d), axis=-1), dot(f, d))

    # ------------------------------------------------------------------ singularities, rates


    # ------------------------------------------------------------------ limits


    def _candidates(self, qf, near_f, start=0):
        """``(ok, candidates (n, 2, N), None)`` for quaternions qf (N, 4) (rows from ``start``)."""
        values = self._forms.batch(qf)
        if self.n == 2:
            return self._aim_candidates(values, near_f) + (None,)
        c, wp, wq, yp, yq = values
        with np.errstate(invalid="ignore", divide="ignore"):
            ok, s2, branches = solve_orientation(self._aim, self._rev, c, wp, wq, yp, yq, NP)
        cands = np.empty((3, 2, len(qf)))
        for b, branch in enumerate(branches):
            for j, theta in enumerate(branch):
                cands[j, b] = theta
        near_lock = np.flatnonzero(s2 < FIX_TOL ** 2)
        if near_lock.size:
            self._fix_lock(qf[near_lock], near_f[0, near_lock], s2[near_lock] < LOCK_TOL ** 2, cands, near_lock)
        return np.broadcast_to(ok, (len(qf),)), cands, None

    def _pointing_candidates(self, d, near_f, start=0):
        """2-axis: ``(ok, candidates (2, 2, N), None)`` aiming at unit directions d (N, 3)."""
        aim = self._aim
        return self._aim_candidates(np.stack([d @ aim.a1, d @ aim.ep, d @ aim.eq]), near_f) + (None,)

    def _fix_lock(self, q, near1, at_lock, cands, rows) -> None:
        """Near gimbal lock: the inner angle from the residual rotation (exact whatever the
        outer angle); at lock the outer angle is ``near``'s."""
        a1, a2, a3 = self.axes
        chain_q = q if self._payload_is_identity else Q.multiply(q, Q.conjugate(self.payload_rotation))
        for b in range(2):
            t1 = np.where(at_lock, near1, cands[0, b, rows])
            q12 = Q.multiply(Q.from_axis_angle(a1, t1), Q.from_axis_angle(a2, cands[1, b, rows]))
            q3 = Q.multiply(Q.conjugate(q12), chain_q)
            cands[0, b, rows] = t1
            cands[2, b, rows] = 2.0 * np.arctan2(q3[:, :3] @ a3, q3[:, 3])

    def _aim_candidates(self, coords, near_f, aim=None):
        """2-axis aim: ``(ok, candidates (2, 2, N))`` from the target's coordinates (3, N)
        along a1 and in a1's plane basis; at lock the outer angle is near's."""
        aim = self._aim if aim is None else aim
        c, tp, tq = coords
        with np.errstate(invalid="ignore", divide="ignore"):
            ok, s2, branches = solve_aim(aim, c, tp, tq, NP)
        cands = np.empty((2, 2, len(c)))
        for b, branch in enumerate(branches):
            for j, theta in enumerate(branch):
                cands[j, b] = theta
        lock = s2 < LOCK_TOL ** 2
        cands[0, :, lock] = near_f[0, lock, None]
        return np.broadcast_to(ok, (len(c),)), cands

    def _point3_candidates(self, d, near_f, start=0):
        """3-axis pointing: hold one joint at near, aim with the other two.
        ``(exists (N,), candidates (3, 6, N), valid (6, N))``."""
        a1, a2, a3 = self.axes
        f = self._forward_base
        n1, n2, n3 = near_f
        cands, valid = [], []

        def add(aim, target, near_outer, held, index):
            coords = np.stack([dot(target, aim.a1), dot(target, aim.ep), dot(target, aim.eq)])
            ok, sub = self._aim_candidates(coords, near_outer[None], aim)
            ok = ok & ~np.broadcast_to(aim.degenerate, ok.shape)
            free = [j for j in range(3) if j != index]
            block = np.empty((3, 2, len(d)))
            block[index] = held
            block[free] = sub
            cands.append(block)
            valid.extend([ok, ok])

        # θ2 held first (ties keep a yaw-roll-pitch gimbal's roll): R1 R(M a3) (M f) = d, M = R2(θ2)
        add(Aim(a1, rodrigues(a2, n2, a3), rodrigues(a2, n2, f)), d, n1, n2, 1)
        # θ1 held: R2 R3 f = R1(θ1)ᵀ d
        add(self._aim23, rodrigues(a1, -n1, d), n2, n1, 0)
        # θ3 held: R1 R2 (R3 f) = d
        add(Aim(a1, a2, rodrigues(a3, n3, f)), d, n1, n3, 2)
        valid = np.stack(valid)
        exists = valid.any(axis=0)
        if not exists.all():
            raise ReachabilityError(self._workspace_message(start + np.flatnonzero(~exists), start + len(d),
                                                            "direction"))
        return exists, np.concatenate(cands, axis=1), valid

    # ------------------------------------------------------------------ internals: fast paths


    # ------------------------------------------------------------------ internals: policy

    def _solve(self, rows, near_f, candidates, policy, max_jump, batch, what):
        """Solve the rows (N, k) chunk by chunk (temporaries stay in cache): candidates,
        choice, ``max_jump``; then apply the policy and return (..., n) sample-major."""
        count = len(rows)
        angles, ok, forced = np.empty((self.n, count)), np.empty(count, bool), np.zeros(count, bool)
        inside = True
        for part in _chunks(count):
            ok[part], cands, valid = candidates(rows[part], near_f[:, part], part.start)
            choice = Choice(cands, near_f[:, part], self._lo, self._hi, valid)
            angles[:, part] = choice.angles
            if max_jump is not None:
                free, near = choice.free(), near_f[:, part]
                jump = np.abs(choice.angles - near).max(axis=0)
                forced[part] = (jump > max_jump) & (np.abs(free - near).max(axis=0) <= max_jump) \
                    & self._outside(free).any(axis=0)
                angles[:, part] = np.where(forced[part], free, choice.angles)
            inside = inside and bool(choice.feasible.all())  # then nothing is outside the limits
        return self._apply_policy(angles, ok, forced, policy, what, max_jump, batch, inside and not forced.any())


    # ------------------------------------------------------------------ internals: inputs


    @staticmethod
    def _as_batch(x, size, name, nonzero=False) -> np.ndarray:
        """``x`` as a float array (..., size), finite (and with nonzero rows if asked)."""
        arr = np.asarray(x, dtype=float)
        if arr.ndim == 0 or arr.shape[-1] != size:
            raise ValueError(f"{name}: expected shape (..., {size}), got {arr.shape}")
        total = float(np.add.reduce(arr, axis=None))
        if not math.isfinite(total) and not np.isfinite(arr).all():
            _raise_at(name, ~np.isfinite(arr).all(axis=-1), "expected finite numbers")
        if nonzero:
            norm2 = (np.square(arr.reshape(-1, size)) @ np.ones(size)).reshape(arr.shape[:-1])
            if norm2.min(initial=math.inf) < 1e-300:
                _raise_at(name, norm2 < 1e-300, f"expected a nonzero {'quaternion' if size == 4 else 'vector'}")
        return arr

    def _as_angles(self, angles) -> np.ndarray:
        return self._as_batch(angles, self.n, "angles")

    def _as_near(self, near, batch) -> np.ndarray:
        """``near`` as joint-major (n, N)."""
        count = int(np.prod(batch, dtype=int))
        if near is None:
            return np.zeros((self.n, count))
        near = self._as_batch(near, self.n, "near")
        try:
            flat = np.broadcast_to(near, batch + (self.n,)).reshape(count, self.n)
        except ValueError:
            raise ValueError(f"near: shape {near.shape} does not broadcast to {batch + (self.n,)}") from None
        return np.ascontiguousarray(flat.T)


