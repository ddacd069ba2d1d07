"""Closed-form joint solutions of 2- and 3-axis revolute chains (private to kinematics).

The one sub-problem everything reduces to is the *aim*: find θ1, θ2 with

    R(a1, θ1) R(a2, θ2) u = t              (u, t unit vectors, a1 ∦ a2, u ∦ a2)

Since R(a1, θ1) leaves the a1 component alone, θ2 solves ``a1·R(a2, θ2) u = a1·t = c``.
With Rodrigues, ``a1·R(a2, θ) u = C + A cos θ + B sin θ`` where ``C = (a1·a2)(a2·u)``,
``A = a1·u − C``, ``B = a1·(a2 × u)``; so ``r cos(θ2 − φ) = c − C`` with ``r = |(A, B)|``,
``φ = atan2(B, A)``: two solutions ``θ2 = φ ± ψ``. Then θ1 turns ``v = R(a2, θ2) u`` onto
``t`` about a1: the difference of their polar angles in the plane ⊥ a1.

``sin ψ`` is not taken as ``sqrt(1 − cos²ψ)`` (that loses half the digits where the two
solutions meet, i.e. at gimbal lock) but from the exact identity
``r² − (c − C)² = s² + g₊g₋ + g₊(1 + c) + g₋(1 − c)`` with ``s² = |a1 × t|²`` (computed
from t's components ⊥ a1, without cancellation) and the geometry constants
``g₊ = r + C − 1``, ``g₋ = r − C − 1``. Both vanish for the usual gimbals (the axes can
reach every orientation, e.g. Z-X-Y): then ``r sin ψ = s`` exactly. Otherwise some
orientations are outside the workspace of the axes (``|c − C| > r``).

A 3-axis orientation ``R = R1 R2 R3`` (Davenport angles, Shuster & Markley's
generalization of Euler angles) is the aim of ``u = a3`` onto ``t = R a3`` for θ1, θ2 and,
by the same formulas on the reversed chain ``Rᵀ = R3(−θ3) R2(−θ2) R1(−θ1)``, the aim of
``a1`` onto ``Rᵀ a1`` for θ3. Every input is a bilinear form ``aᵀ R(q) b`` of the
quaternion, i.e. a quadratic form in its components: a batch needs one small matrix
product, no rotation matrices.

The arithmetic is written once for Python floats and numpy arrays alike (``ops`` supplies
sqrt, atan2 and max(x, 0)); the float path is the single-call fast path. In batches, terms
with an exact geometry constant 0 or ±1 cost nothing (``Exact``), so the usual orthogonal
gimbals need a handful of array operations. Batches are laid out joint-major: candidates
(n joints, B branches, N samples).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

TWO_PI = 2.0 * math.pi
#: |a1 × t| below this is exact gimbal lock: the outer angle is kept from ``near`` (which
#: costs at most this times the outer angle's offset in accuracy; above it the outer angle
#: is computed, with an error of about 1e-16 / |a1 × t| that the inner angle makes up).
LOCK_TOL = 1e-12
#: |a1 × t| below this: the inner angle is taken from the residual rotation, which stays
#: exact however badly the outer angle is conditioned (the formula loses 1e-16 / |a1 × t|).
FIX_TOL = 1e-3
#: r² − (c − C)² down to −this counts as on the workspace boundary (rounding).
WORKSPACE_TOL = 1e-9
#: an angle this far (rad) outside a joint limit still counts as inside (and is put on it).
LIMIT_TOL = 1e-9
#: geometry smaller than this (r, i.e. sin of axis angles) makes an aim degenerate.
DEGENERATE_TOL = 1e-9



def dot(a, b):
    """Dot product over the last axis (numpy, broadcasting)."""
    return np.einsum("...i,...i->...", a, b)


def plane_basis(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors (e_p, e_q) ⊥ unit ``a`` (..., 3) with e_p × e_q = a."""
    helper = np.where((np.abs(a[..., 0]) < 0.7)[..., None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    ep = helper - dot(helper, a)[..., None] * a
    ep = ep / np.sqrt(dot(ep, ep))[..., None]
    return ep, np.cross(a, ep)


def rodrigues(axis: np.ndarray, angle, v: np.ndarray) -> np.ndarray:
    """R(axis, angle) v for unit ``axis`` (..., 3), ``angle`` (...) rad, ``v`` (..., 3)."""
    c, s = np.cos(angle)[..., None], np.sin(angle)[..., None]
    return v * c + np.cross(axis, v) * s + axis * (dot(axis, v)[..., None] * (1.0 - c))


def wrap(angle):
    """Angle(s) wrapped to [−π, π) (unchanged, bit for bit, when already there)."""
    return angle - TWO_PI * np.floor((angle + math.pi) / TWO_PI)


class Exact:
    """An exact geometry constant 0, 1 or −1 in the batch formulas.

    Multiplying an array by it or adding it costs no array operation (``__array_ufunc__ =
    None`` makes numpy hand ``array * Exact`` over to us), so the formulas are written once
    in full and the usual orthogonal gimbals, where most constants are 0 or ±1, still cost
    only the operations they need. The float fast path uses plain floats instead.
    """

    __array_ufunc__ = None
    __slots__ = ("value",)

    def __init__(self, value: float):
        self.value = value

    def __repr__(self) -> str:
        return f"Exact({self.value:g})"

    def __float__(self) -> float:
        return float(self.value)

    def __neg__(self):
        return Exact(-self.value)

    def __mul__(self, other):
        if isinstance(other, Exact):
            return Exact(self.value * other.value)
        return ZERO if self.value == 0 else other if self.value == 1 else -other

    __rmul__ = __mul__

    def __add__(self, other):
        if isinstance(other, Exact):
            return exact(self.value + other.value)
        return other if self.value == 0 else other + self.value

    __radd__ = __add__

    def __sub__(self, other):
        return self + (-other)

    def __rsub__(self, other):
        return other if self.value == 0 else other - self.value


ZERO = Exact(0.0)


def exact(value):
    """``value`` as an ``Exact`` when it is 0 or ±1 (within 1e-15), else unchanged."""
    if isinstance(value, Exact) or np.ndim(value):
        return value
    for special in (0.0, 1.0, -1.0):
        if abs(value - special) < 1e-15:
            return Exact(special)
    return float(value)


def _plain(x):
    return float(x) if isinstance(x, Exact) else x


def _atan2(y, x):
    return np.arctan2(_plain(y), _plain(x))


PY = SimpleNamespace(sqrt=math.sqrt, atan2=math.atan2, max0=lambda x: x if x > 0.0 else 0.0)
NP = SimpleNamespace(sqrt=np.sqrt, atan2=_atan2, max0=lambda x: np.maximum(x, 0.0))


class Aim:
    """Constants of the aim ``R(a1, θ1) R(a2, θ2) u = t`` (see the module docstring).

    ``a1``, ``a2``, ``u`` are unit vectors (3,) or per-sample arrays (..., 3).
    ``degenerate`` flags a1 ∥ a2 or u ∥ a2; ``full_reach`` that every t is reachable
    (g₊ = g₋ = 0). The formulas read their constants from ``py`` (Python floats, for the
    single-call path) or ``np`` (with exact 0/±1 as ``Exact``, for batches).
    """

    def __init__(self, a1, a2, u):
        a1, a2, u = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (a1, a2, u)))
        k2u = dot(a2, u)
        C = dot(a1, a2) * k2u
        b = np.cross(a2, u)
        A, B = dot(a1, u) - C, dot(a1, b)
        r = np.hypot(A, B)
        self.degenerate = r < DEGENERATE_TOL
        r = np.where(self.degenerate, 1.0, r)
        gp, gm = r + C - 1.0, r - C - 1.0
        self.a1, self.A, self.B = a1, A, B
        self.ep, self.eq = plane_basis(a1)
        u_par = k2u[..., None] * a2
        u_perp = u - u_par
        consts = dict(
            C=C, inv_r=1.0 / r, cphi=A / r, sphi=B / r, gp=gp, gm=gm, gg=gp * gm,
            alpha_p=dot(u_par, self.ep), alpha_q=dot(u_par, self.eq),
            beta_p=dot(u_perp, self.ep), beta_q=dot(u_perp, self.eq),
            gamma_p=dot(b, self.ep), gamma_q=dot(b, self.eq))
        if a1.ndim == 1:
            for name in ("gp", "gm", "gg"):  # exactly 0 for the usual gimbals
                consts[name] = 0.0 if abs(consts[name]) < 1e-12 else consts[name]
            self.np = SimpleNamespace(**{k: exact(float(v)) for k, v in consts.items()})
            self.py = SimpleNamespace(**{k: float(_plain(v)) for k, v in vars(self.np).items()})
            self.degenerate = bool(self.degenerate)
            self.frame = tuple(tuple(v.tolist()) for v in (a1, self.ep, self.eq))
            self.full_reach = self.py.gp == 0.0 and self.py.gm == 0.0
        else:
            self.np = self.py = SimpleNamespace(**consts)
            self.full_reach = False

    def middle(self, c, s2, ops):
        """Both θ2 for ``a1·t = c``, ``|a1 × t|² = s2``: ``(ok, [(cos, sin), (cos, sin)])``.

        ``ok`` is True (every sample) or False/a mask where t is outside the workspace of
        the axes; there (batch only) the boundary solution nearest it is returned twice.
        """
        k = self.np if ops is NP else self.py
        x = c - k.C
        if self.full_reach:
            ok, h = True, ops.sqrt(s2)
        else:
            h2 = s2 + k.gg + k.gp * (1.0 + c) + k.gm * (1.0 - c)
            ok = h2 >= -WORKSPACE_TOL
            h = ops.sqrt(ops.max0(h2))
        cpsi, spsi = k.inv_r * x, k.inv_r * h
        if ops is NP and ok is not True and not np.all(ok):
            cpsi = np.where(ok, _plain(cpsi), np.sign(x))
        return ok, [(k.cphi * cpsi + k.sphi * spsi, k.sphi * cpsi - k.cphi * spsi),   # θ2 = φ − ψ
                    (k.cphi * cpsi - k.sphi * spsi, k.sphi * cpsi + k.cphi * spsi)]   # θ2 = φ + ψ

    def outer(self, cos2, sin2, tp, tq, ops):
        """θ1 turning ``v = R(a2, θ2) u`` onto t, given t's coordinates (tp, tq) ⊥ a1."""
        k = self.np if ops is NP else self.py
        vp = k.alpha_p + k.beta_p * cos2 + k.gamma_p * sin2
        vq = k.alpha_q + k.beta_q * cos2 + k.gamma_q * sin2
        return ops.atan2(vp * tq - vq * tp, vp * tp + vq * tq)

    def jacobian_det(self, theta2):
        """``a1·(a2 × R(a2, θ2) u) = B cos θ2 − A sin θ2`` (numpy), i.e. det[a1, a2', u'] of
        the outer axis, the middle axis and u after the outer joint (all in the base frame).

        Zero where the two solutions meet: gimbal lock, or a fold of the workspace.
        """
        return self.B * np.cos(theta2) - self.A * np.sin(theta2)


def solve_aim(aim: Aim, c, tp, tq, ops):
    """``(ok, s2, [(θ1, θ2), (θ1, θ2)])`` of ``aim`` for t = (c along a1, tp, tq ⊥ a1)."""
    s2 = tp * tp + tq * tq
    ok, branches = aim.middle(c, s2, ops)
    return ok, s2, [(aim.outer(cs, sn, tp, tq, ops), ops.atan2(sn, cs)) for cs, sn in branches]


def solve_orientation(aim: Aim, rev: Aim, c, wp, wq, yp, yq, ops):
    """``(ok, s2, [(θ1, θ2, θ3)] * 2)`` of a 3-axis chain.

    ``aim`` = Aim(a1, a2, a3), ``rev`` = Aim(a3, a2, a1); ``c = a1ᵀ R a3``, (wp, wq) the
    components of ``R a3`` ⊥ a1 (aim's plane basis), (yp, yq) those of ``Rᵀ a1`` ⊥ a3
    (rev's plane basis).
    """
    s2 = wp * wp + wq * wq
    ok, branches = aim.middle(c, s2, ops)
    return ok, s2, [(aim.outer(cs, sn, wp, wq, ops), ops.atan2(sn, cs), -rev.outer(cs, -sn, yp, yq, ops))
                    for cs, sn in branches]


# ----------------------------------------------------------------- quadratic forms of q

# (|q|² R(q))_ij as coefficients of the monomials x², y², z², w², xy, xz, xw, yz, yw, zw.
_MONOMIALS = ((0, 0), (1, 1), (2, 2), (3, 3), (0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
_R_TERMS = np.zeros((3, 3, 10))
for (_i, _j), _terms in {
    (0, 0): {0: 1, 1: -1, 2: -1, 3: 1}, (0, 1): {4: 2, 9: -2}, (0, 2): {5: 2, 8: 2},
    (1, 0): {4: 2, 9: 2}, (1, 1): {0: -1, 1: 1, 2: -1, 3: 1}, (1, 2): {7: 2, 6: -2},
    (2, 0): {5: 2, 8: -2}, (2, 1): {7: 2, 6: 2}, (2, 2): {0: -1, 1: -1, 2: 1, 3: 1},
}.items():
    for _k, _v in _terms.items():
        _R_TERMS[_i, _j, _k] = _v


class Forms:
    """Evaluates ``[aᵀ R(q) b for (a, b) in pairs]`` for the rotation of q, batch or single.

    The quaternion need not be unit (every form is divided by |q|²); q and −q agree.
    """

    def __init__(self, pairs):
        coef = np.stack([np.einsum("i,j,ijk->k", a, b, _R_TERMS) for a, b in pairs])
        coef[np.abs(coef) < 1e-15] = 0.0
        norm = np.zeros((1, 10))
        norm[0, :4] = 1.0
        self.coef = np.ascontiguousarray(np.vstack([coef, norm]))  # last row: |q|²
        used = np.flatnonzero(np.any(self.coef != 0.0, axis=0))
        self._used = [(k, _MONOMIALS[k]) for k in used]
        self._coef_used = np.ascontiguousarray(self.coef[:, used])
        self.rows = [tuple((k, c) for k, c in enumerate(row.tolist()) if c != 0.0) for row in coef]

    def batch(self, q: np.ndarray) -> np.ndarray:
        """(N, 4) nonzero quaternions → values (len(pairs), N)."""
        components = np.ascontiguousarray(q.T)  # x, y, z, w rows: contiguous products
        m = np.empty((len(self._used), len(q)))
        for row, (_, (i, j)) in zip(m, self._used):
            np.multiply(components[i], components[j], out=row)
        out = self._coef_used @ m
        out[:-1] /= out[-1]
        return out[:-1]

    def single(self, x, y, z, w):
        """One quaternion as floats → list of values (|q|² must be nonzero)."""
        m = (x * x, y * y, z * z, w * w, x * y, x * z, x * w, y * z, y * w, z * w)
        k = 1.0 / (m[0] + m[1] + m[2] + m[3])
        out = []
        for row in self.rows:  # (monomial, coefficient) pairs, zeros left out
            total = 0.0
            for i, c in row:
                total += m[i] * c
            out.append(k * total)
        return out


# ------------------------------------------------------------- choosing among solutions


def copies_in_limits(theta, near, lo: float, hi: float):
    """The 2π copies of ``theta`` (B, N) nearest ``near`` (N,) inside [lo, hi] (numpy):
    ``(values, inside)``. ``inside`` is None when some copy always fits (no finite range
    narrower than 2π); where it is False the value is meaningless.
    """
    if lo == -math.inf and hi == math.inf:
        return theta - TWO_PI * np.rint((theta - near) / TWO_PI), None
    if hi - lo < TWO_PI:  # at most one copy fits: the lowest one above lo
        value = theta - TWO_PI * np.floor((theta - lo + LIMIT_TOL) / TWO_PI)
        inside = value <= hi + LIMIT_TOL
        return np.clip(value, lo, hi, out=value), inside
    value = theta - TWO_PI * np.rint((theta - near) / TWO_PI)  # nearest copy: mostly inside
    if np.all((value >= lo) & (value <= hi)):
        return value, None
    tol = LIMIT_TOL / TWO_PI
    kmin = np.ceil((lo - theta) / TWO_PI - tol)
    kmax = np.floor((hi - theta) / TWO_PI + tol)
    k = np.minimum(np.maximum(np.rint((near - theta) / TWO_PI), kmin), kmax)
    return np.clip(theta + TWO_PI * k, lo, hi), None


def nearest_copies(theta, near):
    """The 2π copies of ``theta`` nearest ``near``, ignoring limits (numpy)."""
    return theta - TWO_PI * np.rint((theta - near) / TWO_PI)


def least_violation(theta, lo: float, hi: float):
    """For joint angles ``theta`` with no copy inside a range narrower than 2π: the copy
    least outside it and by how much (rad), ``(values, violations)`` (numpy)."""
    above = theta - TWO_PI * np.floor((theta - lo) / TWO_PI)  # lowest copy ≥ lo
    over, under = above - hi, lo - (above - TWO_PI)
    return np.where(over < under, above, above - TWO_PI), np.maximum(np.minimum(over, under), 0.0)


class Choice:
    """The winner among candidate joint solutions (numpy, joint-major).

    ``cands`` (n, B, N) joint angles of B candidates for N samples, ``near`` (n, N),
    ``lo``/``hi`` (n,) limits, ``valid`` (B, N) marks candidates that exist (default all).
    Each candidate's joints take their 2π copy nearest ``near`` inside the limits; the
    winner is the candidate inside the limits nearest ``near`` (Euclidean in joint
    space), else the one least outside them (``feasible`` False; ``angles`` then hold the
    angles needed, outside the limits). ``free()`` is the overall nearest candidate
    ignoring the limits.
    """

    def __init__(self, cands, near, lo, hi, valid=None):
        n, branches, count = cands.shape
        self._cands, self._near, self._valid = cands, near, valid
        value = np.empty_like(cands)
        feasible = None if valid is None else valid.copy()
        dist = np.zeros((branches, count))
        for j in range(n):
            value[j], inside = copies_in_limits(cands[j], near[j], lo[j], hi[j])
            if inside is not None:
                feasible = inside if feasible is None else feasible & inside
            d = value[j] - near[j]
            dist += d * d
        if feasible is not None:
            dist = np.where(feasible, dist, np.inf)
        best = (dist[1] < dist[0]).astype(np.intp) if branches == 2 else np.argmin(dist, axis=0)
        index = best * count + np.arange(count)  # into the flattened (B, N) plane
        self.angles = np.take(value.reshape(n, -1), index, axis=1)
        self.feasible = np.ones(count, bool) if feasible is None else feasible.reshape(-1).take(index)
        bad = np.flatnonzero(~self.feasible)
        if bad.size:
            self.angles[:, bad] = self._least_violation(bad, lo, hi)

    def _least_violation(self, rows, lo, hi):
        cands, near = self._cands[:, :, rows], self._near[:, rows]
        value = np.empty_like(cands)
        violation = np.zeros(cands.shape[1:])
        for j in range(len(cands)):
            if hi[j] - lo[j] < TWO_PI:
                value[j], v = least_violation(cands[j], lo[j], hi[j])
                violation += v
            else:
                value[j] = copies_in_limits(cands[j], near[j], lo[j], hi[j])[0]
        if self._valid is not None:
            violation[~self._valid[:, rows]] = np.inf
        return value[:, np.argmin(violation, axis=0), np.arange(len(rows))]

    def free(self):
        """(n, N): the candidate nearest ``near`` over all 2π copies, limits ignored."""
        value = nearest_copies(self._cands, self._near[:, None, :])
        dist = ((value - self._near[:, None, :]) ** 2).sum(axis=0)
        if self._valid is not None:
            dist[~self._valid] = np.inf
        return value[:, np.argmin(dist, axis=0), np.arange(value.shape[2])]


def copy_in_limits(theta: float, near: float, lo: float, hi: float) -> float | None:
    """The 2π copy of ``theta`` nearest ``near`` inside [lo, hi] (floats), or None."""
    k0 = round((near - theta) / TWO_PI)
    value = theta + TWO_PI * k0
    if lo <= value <= hi:
        return value
    tol = LIMIT_TOL / TWO_PI
    kmin = -math.inf if lo == -math.inf else math.ceil((lo - theta) / TWO_PI - tol)
    kmax = math.inf if hi == math.inf else math.floor((hi - theta) / TWO_PI + tol)
    if kmin > kmax:
        return None
    return min(max(theta + TWO_PI * min(max(k0, kmin), kmax), lo), hi)


def choose_one(cands, near, lo, hi):
    """Fast-path ``Choice`` for one sample (floats): the winner, or None if no candidate
    is inside the limits (the caller then takes the batch path for the report)."""
    best, best_dist = None, math.inf
    for cand in cands:
        values = []
        dist = 0.0
        for theta, nr, low, high in zip(cand, near, lo, hi):
            value = theta + TWO_PI * round((nr - theta) / TWO_PI)
            if not low <= value <= high:
                value = copy_in_limits(theta, nr, low, high)
                if value is None:
                    break
            values.append(value)
            dist += (value - nr) ** 2
            if dist >= best_dist:  # farther already than the best so far: it cannot win
                break
        else:
            if dist < best_dist:
                best, best_dist = values, dist
    return best
