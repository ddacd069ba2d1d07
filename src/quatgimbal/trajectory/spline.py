"""Paths through a list of orientations (waypoints).

``Waypoints(qs, times=None, max_rate=None, max_accel=None, mode="smooth")``

* ``mode="smooth"``: a C2 cubic spline on SO(3), the "cumulative rotation vector" spline
  (the one scipy's ``RotationSpline`` builds). On segment i,
  ``q(t) = exp(r_i(t − t_i)) ⊗ q_i`` with a cubic ``r_i(u)`` in the BASE-frame rotation
  vector, ``r_i(0) = 0`` and ``r_i(h_i) = log(q_{i+1} q_i⁻¹)`` (the shortest turn between
  consecutive waypoints, after ``make_continuous``). The knot angular velocities are
  solved for (a block-tridiagonal system, iterated because the angular acceleration is
  nonlinear in ``ṙ``) so that ω AND α are continuous at every waypoint. C2 was chosen
  over SQUAD (C1 only) because a servo tracking a path whose acceleration jumps sees a
  torque step at each waypoint; with C2 the commanded acceleration (the feed-forward)
  is continuous. The path passes exactly through every waypoint at its time.
  End condition ``end="rest"`` (default): ω = 0 at the first and last waypoint, so the
  path starts and ends at rest and joins rest-to-rest moves. ``end="chord"``: ω at each
  end is the end segment's rotation vector divided by its duration (scipy's choice,
  for comparison; the path then starts and stops with a velocity step).
* ``mode="stop"``: rest-to-rest moves from waypoint to waypoint (stop at each one), each
  along the great arc with its own timing law.

Times: either ``times`` (N,) in seconds, starting at 0 and strictly increasing, or
``max_rate`` (rad/s) and ``max_accel`` (rad/s²) from which they are computed. For
``stop`` that gives time-optimal trapezoid legs (scurve legs with ``max_jerk``); with
``times`` the legs use ``timing`` ("min_jerk" default, or "linear"). For ``smooth`` the
segment durations are first allocated from the angles and the limits, refined per
segment, then scaled together so the peak |ω| and |α| over the whole path are 0.995 of
the limits (a uniform time scaling of this spline is exact: ω scales by 1/c, α by 1/c²).
"""

from __future__ import annotations

import bisect

import numpy as np

from .. import quaternion as quat
from ..errors import QuatgimbalError
from . import _so3
from .base import Trajectory
from .move import Move
from .sequence import Sequence
from .timing import linear, min_jerk, scurve, trapezoid

__all__ = ["Waypoints"]

LIMIT_MARGIN = 0.995     # computed smooth timings peak at this fraction of the limits
_SOLVER_TOL = 1e-12      # relative change of the knot rates that ends the iteration
_SOLVER_MAX_ITER = 60
_SAMPLES_PER_SEGMENT = 48


class Waypoints(Trajectory):
    """A path through orientations ``qs`` (N, 4), N >= 2; see the module docstring.

    Attributes: ``qs`` (N, 4) unit and sign-continuous, ``times`` (N,) s, ``mode``,
    ``end``, ``duration``; smooth mode also ``knot_rates`` (N, 3), the base-frame angular
    velocity at each waypoint (rad/s).
    """

    def __init__(self, qs, times=None, max_rate=None, max_accel=None, mode: str = "smooth", *,
                 max_jerk=None, end: str = "rest", timing: str = "min_jerk"):
        qs = quat.normalize(np.asarray(qs, dtype=float))
        if qs.ndim != 2 or len(qs) < 2:
            raise ValueError(f"Waypoints: expected at least 2 quaternions, shape (N, 4), got {qs.shape}")
        if mode not in ("smooth", "stop"):
            raise ValueError(f"Waypoints: mode must be 'smooth' or 'stop', got {mode!r}")
        if end not in ("rest", "chord"):
            raise ValueError(f"Waypoints: end must be 'rest' or 'chord', got {end!r}")
        self.qs = quat.make_continuous(qs)
        self.mode, self.end_condition = mode, end
        limits = _limits(max_rate, max_accel, max_jerk)
        if times is None and limits is None:
            raise ValueError("Waypoints: give either times or max_rate and max_accel")
        if times is not None and limits is not None:
            raise ValueError("Waypoints: give times or limits, not both")
        self.max_rate, self.max_accel, self.max_jerk = limits or (None, None, None)
        # base-frame turn from each waypoint to the next (shortest: w >= 0 after make_continuous)
        self._steps = quat.to_rotvec(quat.multiply(self.qs[1:], quat.conjugate(self.qs[:-1])))
        if times is not None:
            times = _check_times(times, len(qs))
        if mode == "stop":
            self._build_stop(times, timing)
        else:
            self._build_smooth(times)
        self.duration = float(self.times[-1])

    # ------------------------------------------------------------------------- stop

    def _build_stop(self, times, timing: str):
        if times is not None:
            if timing not in ("min_jerk", "linear"):
                raise ValueError(f"Waypoints: with times, the stop-mode timing must be 'min_jerk' or "
                                 f"'linear', got {timing!r}")
            law = {"min_jerk": min_jerk, "linear": linear}[timing]
            laws = [law(h) for h in np.diff(times)]
        elif self.max_jerk is not None:
            laws = [scurve(self.max_rate, self.max_accel, self.max_jerk)] * (len(self.qs) - 1)
        else:
            laws = [trapezoid(self.max_rate, self.max_accel)] * (len(self.qs) - 1)
        moves = [Move(a, b, law) for a, b, law in zip(self.qs[:-1], self.qs[1:], laws)]
        self._sequence = Sequence(moves)
        self.times = np.concatenate(([0.0], np.cumsum([m.duration for m in moves])))

    # ----------------------------------------------------------------------- smooth

    def _build_smooth(self, times):
        if times is None:
            if self.max_jerk is not None:
                raise ValueError("Waypoints: max_jerk applies to mode='stop' only (the smooth spline is "
                                 "limited in rate and acceleration)")
            times = self._allocate_times()
        self._solve(np.diff(times))
        self.times = times

    def _solve(self, h: np.ndarray) -> None:
        """Knot rates and segment cubics for segment durations ``h`` (N-1,)."""
        d = self._steps
        n = len(self.qs)
        rates = np.zeros((n, 3))
        if self.end_condition == "chord":
            rates[0], rates[-1] = d[0] / h[0], d[-1] / h[-1]
        jac, jac_inv = _so3.jacobian(d), _so3.inverse_jacobian(d)
        if n > 2:
            rates[1:-1] = 0.5 * (d[:-1] / h[:-1, None] + d[1:] / h[1:, None])  # chord guess
            lower = 2.0 / h[1:-1, None, None] * jac[1:-1]         # multiplies ω_{k-1}
            diag = 4.0 * (1.0 / h[:-1] + 1.0 / h[1:])             # times I, for ω_k
            upper = 2.0 / h[1:-1, None, None] * jac_inv[1:-1]     # multiplies ω_{k+1}
            rhs0 = 6.0 * (d[:-1] / (h[:-1, None] ** 2) + d[1:] / (h[1:, None] ** 2))
            rhs0[0] -= 2.0 / h[0] * jac[0] @ rates[0]
            rhs0[-1] -= 2.0 / h[-1] * jac_inv[-1] @ rates[-1]
            solve = _block_tridiagonal_solver(lower, diag, upper)
            for _ in range(_SOLVER_MAX_ITER):
                end_rates = np.einsum("kij,kj->ki", jac_inv[:-1], rates[1:-1])  # ṙ at the end of segment k-1
                _, nonlinear = _so3.rates(d[:-1], end_rates, np.zeros_like(end_rates))
                new = solve(rhs0 - nonlinear)
                change = np.max(np.abs(new - rates[1:-1]) / (1.0 + np.abs(new)))
                rates[1:-1] = new
                if change < _SOLVER_TOL:
                    break
            else:
                raise QuatgimbalError(
                    f"Waypoints: the spline did not converge in {_SOLVER_MAX_ITER} iterations (last relative "
                    f"change {change:.2g}); waypoints are too far apart for their times - add waypoints or "
                    f"give the segments more time")
        v0 = rates[:-1]
        v1 = np.einsum("kij,kj->ki", jac_inv, rates[1:])
        hh = h[:, None]
        c2 = (3.0 * d - 2.0 * hh * v0 - hh * v1) / hh**2
        c3 = (-2.0 * d + hh * v0 + hh * v1) / hh**3
        self.knot_rates = rates
        self._c = np.stack((v0, c2, c3))   # (3 powers u¹..u³, N-1 segments, 3 components)
        self._c_cols = [np.ascontiguousarray(self._c[p, :, j]) for p in range(3) for j in range(3)]
        self._c_py = [[self._c[p, k].tolist() for p in range(3)] for k in range(len(h))]
        self._q_py = self.qs.tolist()
        self._knots = np.concatenate(([0.0], np.cumsum(h)))
        self._inner_py = self._knots[1:-1].tolist()

    def _allocate_times(self) -> np.ndarray:
        v, a = self.max_rate, self.max_accel
        theta = np.linalg.norm(self._steps, axis=1)
        if not np.any(theta > 0.0):
            return np.arange(len(self.qs)) * 1e-3  # all waypoints equal: a hold
        floor = 1e-3 * (theta.max() / v + v / a)
        h = np.maximum(np.maximum(theta / v, np.sqrt(theta / a)), floor)
        for _ in range(15):  # move time to the segments that need it
            self._solve(h)
            ratio = self._segment_ratios(h)
            h = h * np.clip(ratio, 0.5, 2.0) ** 1.0
        self._solve(h)
        ratio = self._segment_ratios(h).max()
        return np.concatenate(([0.0], np.cumsum(h * ratio / LIMIT_MARGIN)))

    def _segment_ratios(self, h: np.ndarray) -> np.ndarray:
        """Per segment, the time stretch that would bring its peak |ω| and |α| to the limits."""
        knots = np.concatenate(([0.0], np.cumsum(h)))
        u = np.linspace(0.0, 1.0, _SAMPLES_PER_SEGMENT)
        t = (knots[:-1, None] + h[:, None] * u).reshape(-1)
        seg = np.repeat(np.arange(len(h)), len(u))
        _, w, al = self._evaluate(t, seg, t - knots[seg])
        peak_w = np.linalg.norm(w, axis=1).reshape(len(h), -1).max(axis=1)
        peak_a = np.linalg.norm(al, axis=1).reshape(len(h), -1).max(axis=1)
        return np.maximum(peak_w / self.max_rate, np.sqrt(peak_a / self.max_accel))

    # ------------------------------------------------------------------- evaluation

    def _evaluate(self, t, seg, u):
        cols = self._c_cols
        r = np.empty((len(t), 3))
        rd = np.empty((len(t), 3))
        rdd = np.empty((len(t), 3))
        for j in range(3):
            c1, c2, c3 = (np.take(cols[3 * p + j], seg) for p in range(3))
            r[:, j] = ((c3 * u + c2) * u + c1) * u
            rd[:, j] = (3.0 * c3 * u + 2.0 * c2) * u + c1
            rdd[:, j] = 6.0 * c3 * u + 2.0 * c2
        q = _so3.exp_times(r, np.take(self.qs, seg, axis=0))
        w, al = _so3.rates(r, rd, rdd)
        return q, w, al

    def _at_array(self, t):
        if self.mode == "stop":
            return self._sequence._at_array(t)
        tc = np.clip(t, 0.0, self.duration)
        seg = np.searchsorted(self._knots[1:-1], tc, side="right")
        q, w, a = self._evaluate(tc, seg, tc - np.take(self._knots, seg))
        outside = (t < 0.0) | (t > self.duration)
        if outside.any():
            w[outside] = 0.0
            a[outside] = 0.0
        return q, w, a

    def _at_scalar(self, t):
        if self.mode == "stop":
            return self._sequence._at_scalar(t)
        rest = t < 0.0 or t > self.duration
        t = min(max(t, 0.0), self.duration)
        k = bisect.bisect_right(self._inner_py, t)
        u = t - (0.0 if k == 0 else self._inner_py[k - 1])
        (ax, ay, az), (bx, by, bz), (cx, cy, cz) = self._c_py[k]
        r = (((cx * u + bx) * u + ax) * u, ((cy * u + by) * u + ay) * u, ((cz * u + bz) * u + az) * u)
        rd = ((3.0 * cx * u + 2.0 * bx) * u + ax, (3.0 * cy * u + 2.0 * by) * u + ay,
              (3.0 * cz * u + 2.0 * bz) * u + az)
        rdd = (6.0 * cx * u + 2.0 * bx, 6.0 * cy * u + 2.0 * by, 6.0 * cz * u + 2.0 * bz)
        q, w, a = _so3.state_py(r, rd, rdd, self._q_py[k])
        if rest:
            return np.array(q), np.zeros(3), np.zeros(3)
        return np.array(q), np.array(w), np.array(a)

    def __repr__(self) -> str:
        return f"Waypoints({len(self.qs)} waypoints, {self.mode}, {self.duration:.4f} s)"


def _limits(max_rate, max_accel, max_jerk):
    if max_rate is None and max_accel is None and max_jerk is None:
        return None
    if max_rate is None or max_accel is None:
        raise ValueError("Waypoints: give both max_rate (rad/s) and max_accel (rad/s²)")
    law = trapezoid(max_rate, max_accel) if max_jerk is None else scurve(max_rate, max_accel, max_jerk)
    return law.max_rate, law.max_accel, law.max_jerk


def _check_times(times, n: int) -> np.ndarray:
    times = np.asarray(times, dtype=float)
    if times.shape != (n,):
        raise ValueError(f"Waypoints: expected {n} times (one per waypoint), got shape {times.shape}")
    if not np.all(np.isfinite(times)):
        raise ValueError("Waypoints: times must be finite")
    if times[0] != 0.0:
        raise ValueError(f"Waypoints: the first waypoint must be at t = 0, got {times[0]!r} s")
    steps = np.diff(times)
    if np.any(steps <= 0.0):
        k = int(np.argmax(steps <= 0.0))
        raise ValueError(f"Waypoints: times must increase strictly; times[{k + 1}] = {times[k + 1]!r} "
                         f"is not after times[{k}] = {times[k]!r}")
    return times


def _block_tridiagonal_solver(lower, diag, upper):
    """A solver of the block-tridiagonal system with 3x3 blocks, factored once by block
    Gaussian elimination: ``solve(rhs)`` for every right-hand side (the spline's
    fixed-point iteration changes only that). Plain-Python floats: the blocks are too
    small for numpy's per-call cost, and the elimination is sequential.

    Row k: ``lower[k-1] x[k-1] + diag[k] I x[k] + upper[k] x[k+1] = rhs[k]`` for k = 0..m-1
    (``lower`` (m-1, 3, 3) couples row k to x[k-1], ``upper`` (m-1, 3, 3) to x[k+1]).
    """
    m = len(diag)
    lows, ups = _flat3x3(lower), _flat3x3(upper)
    inverse_pivots = [_inv3(_diag3(diag[0]))]
    factors = []
    for k in range(1, m):
        factor = _mul3(lows[k - 1], inverse_pivots[k - 1])
        factors.append(factor)
        fu = _mul3(factor, ups[k - 1])
        d = diag[k]
        inverse_pivots.append(_inv3((d - fu[0], -fu[1], -fu[2], -fu[3], d - fu[4], -fu[5], -fu[6], -fu[7], d - fu[8])))

    def solve(rhs):
        y = rhs.tolist()
        for k in range(1, m):  # forward: y[k] -= factor @ y[k-1]
            y[k] = _sub3(y[k], _apply3(factors[k - 1], y[k - 1]))
        x = [None] * m
        x[-1] = _apply3(inverse_pivots[-1], y[-1])
        for k in range(m - 2, -1, -1):  # back: x[k] = pivot⁻¹ (y[k] - upper @ x[k+1])
            x[k] = _apply3(inverse_pivots[k], _sub3(y[k], _apply3(ups[k], x[k + 1])))
        return np.array(x, dtype=float).reshape(rhs.shape)

    return solve


def _flat3x3(blocks) -> list:
    """(n, 3, 3) blocks as n row-major lists of 9 floats."""
    return np.asarray(blocks, float).reshape(-1, 9).tolist()


def _diag3(d: float) -> tuple:
    return (d, 0.0, 0.0, 0.0, d, 0.0, 0.0, 0.0, d)


def _mul3(a, b) -> tuple:
    """The product of two row-major 3x3 matrices (9 floats each)."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = b
    return (a0 * b0 + a1 * b3 + a2 * b6, a0 * b1 + a1 * b4 + a2 * b7, a0 * b2 + a1 * b5 + a2 * b8,
            a3 * b0 + a4 * b3 + a5 * b6, a3 * b1 + a4 * b4 + a5 * b7, a3 * b2 + a4 * b5 + a5 * b8,
            a6 * b0 + a7 * b3 + a8 * b6, a6 * b1 + a7 * b4 + a8 * b7, a6 * b2 + a7 * b5 + a8 * b8)


def _inv3(a) -> tuple:
    """The inverse of a row-major 3x3 matrix (its adjugate over its determinant; the
    spline's pivots are diagonally dominant, far from singular)."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    c0, c3, c6 = a4 * a8 - a5 * a7, a5 * a6 - a3 * a8, a3 * a7 - a4 * a6
    r = 1.0 / (a0 * c0 + a1 * c3 + a2 * c6)
    return (c0 * r, (a2 * a7 - a1 * a8) * r, (a1 * a5 - a2 * a4) * r,
            c3 * r, (a0 * a8 - a2 * a6) * r, (a2 * a3 - a0 * a5) * r,
            c6 * r, (a1 * a6 - a0 * a7) * r, (a0 * a4 - a1 * a3) * r)


def _apply3(a, v) -> tuple:
    """A row-major 3x3 matrix (9 floats) times a 3-vector."""
    x, y, z = v
    return (a[0] * x + a[1] * y + a[2] * z, a[3] * x + a[4] * y + a[5] * z, a[6] * x + a[7] * y + a[8] * z)


def _sub3(u, v) -> tuple:
    return (u[0] - v[0], u[1] - v[1], u[2] - v[2])
