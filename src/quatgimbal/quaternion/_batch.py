"""Batch kernels of the hot quaternion operations (private; inputs already validated).

Batches are processed in chunks of ``CHUNK`` rows with preallocated buffers and ``out=``
ufunc arguments, so the temporaries stay in cache and a million quaternions cost a few
passes over memory instead of dozens of full-size temporaries.

Tricks used (each keeps plain numpy, no compiled code):

* ``multiply`` views (x, y, z, w) as two complex numbers u = x + iy, v = z + iw. With
  the Hamilton product this gives u_r = u_p ṽ − v̄_p ũ and v_r = ū_p ũ + v_p ṽ where
  (ũ, ṽ) = −i (u_q, v_q): eight complex ufunc calls per chunk instead of 28 real ones.
  A single quaternion times a batch is a 4×4 matrix product (BLAS).
* ``slerp`` gets sin and cos of tΩ from one ``tan(tΩ/2)`` (numpy's tan is SIMD, its sin
  and cos are not): sin = 2τ/(1+τ²), cos = (1−τ²)/(1+τ²); then the weights are
  sin(tΩ)/sin Ω and cos(tΩ) − cot Ω sin(tΩ) = sin((1−t)Ω)/sin Ω. Ω is clamped below at
  1e-150 so q0 = ±q1 gives the exact limits 1 − t and t without a branch.
* Validation costs (almost) no extra pass: the squared norms of rotation inputs are
  computed inside the kernels anyway and checked chunk by chunk before anything is
  divided by them (a NaN or inf makes the check fail too); other inputs are checked
  through the finiteness of the result. On failure the kernel raises ``InvalidInput``
  and the public function re-validates its inputs element-wise to name the culprit.
"""

from __future__ import annotations

import functools

import numpy as np

from ._check import MIN_NORM2

CHUNK = 8192
#: to_matrix's BLAS product stays below OpenBLAS's threading threshold (M·N·K = 2048·9·10):
#: threads on such small products only add overhead, and a lot of it on a busy machine
MATRIX_CHUNK = 2048
TINY_ANGLE = 1e-150

_mul, _add, _sub, _div = np.multiply, np.add, np.subtract, np.divide


def _quiet(kernel):
    """NaN/inf inputs are detected after the arithmetic (see above): keep numpy quiet meanwhile."""

    @functools.wraps(kernel)
    def wrapper(*args):
        with np.errstate(invalid="ignore", over="ignore"):
            return kernel(*args)

    return wrapper
_sqrt, _conj = np.sqrt, np.conjugate


def _chunks(n: int, size: int = 0):
    size = size or CHUNK
    for start in range(0, n, size):
        yield start, min(start + size, n)


class InvalidInput(ValueError):
    """A kernel met a zero-norm, overflowing or non-finite quaternion; the caller re-validates
    its inputs to raise the ValueError that names the argument and index."""


def check_norm2_rows(n2: np.ndarray) -> None:
    """Raise InvalidInput unless every |q|² of the chunk is in [MIN_NORM2, inf) (NaN fails)."""
    if not (n2.min() >= MIN_NORM2 and n2.max() < np.inf):
        raise InvalidInput("quaternion input: zero norm, NaN or inf")


def _rows(a: np.ndarray, lead: tuple[int, ...]) -> np.ndarray:
    """``a`` broadcast to ``lead + a.shape[-1:]`` as a C-contiguous 2-D array (n, k)."""
    if a.shape[:-1] != lead:
        a = np.broadcast_to(a, lead + a.shape[-1:])
    return np.ascontiguousarray(a).reshape(-1, a.shape[-1])


def _transposed(src: np.ndarray, buf: np.ndarray, s: int, e: int) -> np.ndarray:
    """Rows s:e of ``src`` (n, k) copied into ``buf`` as contiguous components (k, m)."""
    view = buf[:, : e - s]
    np.copyto(view, src[s:e].T)
    return view


# ------------------------------------------------------------------------- multiply


def _left_matrix(p: np.ndarray) -> np.ndarray:
    """4×4 L with ``multiply(p, q) == L @ q``."""
    x, y, z, w = p.tolist()
    return np.array([[w, -z, y, x], [z, w, -x, y], [-y, x, w, z], [-x, -y, -z, w]])


def _right_matrix(q: np.ndarray) -> np.ndarray:
    """4×4 R with ``multiply(p, q) == R @ p``."""
    x, y, z, w = q.tolist()
    return np.array([[w, z, -y, x], [-z, w, x, y], [y, -x, w, z], [-x, -y, -z, w]])


@_quiet
def multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    lead = np.broadcast_shapes(p.shape[:-1], q.shape[:-1])
    if p.shape == (4,) and lead:
        return (_rows(q, lead) @ _left_matrix(p).T).reshape(lead + (4,))
    if q.shape == (4,) and lead:
        return (_rows(p, lead) @ _right_matrix(q).T).reshape(lead + (4,))
    pc = _rows(p, lead).view(np.complex128)
    qc = _rows(q, lead).view(np.complex128)
    n = pc.shape[0]
    out = np.empty((n, 4))
    oc = out.view(np.complex128)
    size = min(n, CHUNK)
    conj_p = np.empty((size, 2), np.complex128)
    rot_q = np.empty((size, 2), np.complex128)
    t1 = np.empty(size, np.complex128)
    t2 = np.empty(size, np.complex128)
    for s, e in _chunks(n):
        m = e - s
        a, b = t1[:m], t2[:m]
        cp, rq = conj_p[:m], rot_q[:m]
        _conj(pc[s:e], cp)
        _mul(qc[s:e], -1j, rq)
        _mul(pc[s:e, 0], rq[:, 1], a)
        _mul(cp[:, 1], rq[:, 0], b)
        _sub(a, b, oc[s:e, 0])
        _mul(cp[:, 0], rq[:, 0], a)
        _mul(pc[s:e, 1], rq[:, 1], b)
        _add(a, b, oc[s:e, 1])
    return out.reshape(lead + (4,))


# --------------------------------------------------------------- rotate, to_matrix


def _norm2_rows(qt: np.ndarray, n2: np.ndarray, tmp: np.ndarray) -> None:
    """n2 = |q|² for contiguous components ``qt`` (4, m); ``tmp`` is scratch."""
    x, y, z, w = qt
    _mul(x, x, n2)
    for c in (y, z, w):
        _mul(c, c, tmp)
        _add(n2, tmp, n2)


@_quiet
def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v' = v + w t' + u × t' with t' = (2/|q|²) u × v (the rotation q represents)."""
    lead = np.broadcast_shapes(q.shape[:-1], v.shape[:-1])
    if q.shape == (4,) and lead:
        return (_rows(v, lead) @ to_matrix_rows(q[None])[0].T).reshape(lead + (3,))
    qr, vr = _rows(q, lead), _rows(v, lead)
    n = qr.shape[0]
    out = np.empty((n, 3))
    size = min(n, CHUNK)
    qbuf, vbuf = np.empty((4, size)), np.empty((3, size))
    tmp = np.empty((6, size))
    for s, e in _chunks(n):
        m = e - s
        qt = _transposed(qr, qbuf, s, e)
        x, y, z, w = qt
        a, b, c = _transposed(vr, vbuf, s, e)
        n2, k, tx, ty, tz, r = (row[:m] for row in tmp)
        _norm2_rows(qt, n2, k)
        check_norm2_rows(n2)
        _div(2.0, n2, k)
        for t, p1, c1, p2, c2 in ((tx, y, c, z, b), (ty, z, a, x, c), (tz, x, b, y, a)):
            _mul(p1, c1, t)
            _mul(p2, c2, r)
            _sub(t, r, t)
            _mul(t, k, t)
        for comp, base, t_own, p1, t1, p2, t2 in (
            (0, a, tx, y, tz, z, ty), (1, b, ty, z, tx, x, tz), (2, c, tz, x, ty, y, tx)
        ):
            _mul(w, t_own, n2)
            _add(base, n2, n2)
            _mul(p1, t1, k)
            _add(n2, k, n2)
            _mul(p2, t2, k)
            _sub(n2, k, out[s:e, comp])
    return out.reshape(lead + (3,))


def _matrix_coefficients() -> np.ndarray:
    """C (10, 9): row-major R = (1/|q|²) · products @ C, products = xx yy zz ww xy xz xw yz yw zw."""
    names = ("xx", "yy", "zz", "ww", "xy", "xz", "xw", "yz", "yw", "zw")
    entries = (
        {"xx": 1, "yy": -1, "zz": -1, "ww": 1}, {"xy": 2, "zw": -2}, {"xz": 2, "yw": 2},
        {"xy": 2, "zw": 2}, {"xx": -1, "yy": 1, "zz": -1, "ww": 1}, {"yz": 2, "xw": -2},
        {"xz": 2, "yw": -2}, {"yz": 2, "xw": 2}, {"xx": -1, "yy": -1, "zz": 1, "ww": 1},
    )
    c = np.zeros((10, 9))
    for col, entry in enumerate(entries):
        for name, value in entry.items():
            c[names.index(name), col] = value
    return c


_MATRIX_COEFFICIENTS = _matrix_coefficients()


@_quiet
def to_matrix_rows(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of the rows of ``q`` (n, 4) (any nonzero norm).

    The ten products x², ..., zw of a chunk take four broadcast multiplies in the
    transposed layout; one BLAS product with a constant 10×9 matrix then writes the
    entries straight into the output.
    """
    n = q.shape[0]
    out = np.empty((n, 3, 3))
    flat = out.reshape(n, 9)
    size = min(n, MATRIX_CHUNK)
    qbuf, prod, n2buf = np.empty((4, size)), np.empty((10, size)), np.empty(size)
    for s, e in _chunks(n, MATRIX_CHUNK):
        m = e - s
        qt = _transposed(q, qbuf, s, e)
        pr, n2 = prod[:, :m], n2buf[:m]
        _mul(qt, qt, pr[0:4])
        _mul(qt[0], qt[1:4], pr[4:7])
        _mul(qt[1], qt[2:4], pr[7:9])
        _mul(qt[2], qt[3], pr[9])
        np.add.reduce(pr[0:4], axis=0, out=n2)
        check_norm2_rows(n2)
        _div(1.0, n2, n2)
        _mul(pr, n2, pr)
        np.matmul(pr.T, _MATRIX_COEFFICIENTS, out=flat[s:e])
    return out


def to_matrix(q: np.ndarray) -> np.ndarray:
    lead = q.shape[:-1]
    return to_matrix_rows(np.ascontiguousarray(q).reshape(-1, 4)).reshape(lead + (3, 3))


# --------------------------------------------------------------------------- slerp


def _half_tan_weights(half_angle: np.ndarray, cot, tau2: np.ndarray, w0: np.ndarray, w1: np.ndarray) -> None:
    """From x/2 (overwritten): w1 = sin x, w0 = cos x − cot·sin x, via τ = tan(x/2)."""
    tau = np.tan(half_angle, half_angle)
    _mul(tau, tau, tau2)
    _add(tau2, 1.0, w0)
    _div(2.0, w0, w0)  # 2/(1+τ²)
    _mul(tau, w0, w1)  # sin x
    _sub(w0, 1.0, w0)  # 2/(1+τ²) − 1 = (1−τ²)/(1+τ²) = cos x
    _mul(w1, cot, tau2)
    _sub(w0, tau2, w0)


def slerp_fixed(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Slerp between unit quaternions a, b (4,) with a·b >= 0 at every t (any shape)."""
    ax, ay, az, aw = a.tolist()
    bx, by, bz, bw = b.tolist()
    cos = min(ax * bx + ay * by + az * bz + aw * bw, 1.0)
    dx, dy, dz, dw = ax - bx, ay - by, az - bz, aw - bw
    sx, sy, sz, sw = ax + bx, ay + by, az + bz, aw + bw
    # Ω = 2 atan2(|a − b|, |a + b|): accurate at every angle
    half = float(np.arctan2(np.sqrt(dx * dx + dy * dy + dz * dz + dw * dw),
                            np.sqrt(sx * sx + sy * sy + sz * sz + sw * sw)))
    omega = max(2.0 * half, TINY_ANGLE)
    sin = max(float(np.sin(omega)), TINY_ANGLE)
    cot = cos / sin
    ends = np.stack((a, b / sin))
    flat = np.ascontiguousarray(t).reshape(-1)
    n = flat.shape[0]
    out = np.empty((n, 4))
    size = min(n, CHUNK)
    weights = np.empty((2, size))
    tmp = np.empty((2, size))
    for s, e in _chunks(n):
        m = e - s
        w = weights[:, :m]
        halfx, tau2 = tmp[0, :m], tmp[1, :m]
        _mul(flat[s:e], 0.5 * omega, halfx)
        _half_tan_weights(halfx, cot, tau2, w[0], w[1])
        np.matmul(w.T, ends, out=out[s:e])
    return out.reshape(t.shape + (4,))


@_quiet
def slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    lead = np.broadcast_shapes(q0.shape[:-1], q1.shape[:-1], t.shape)
    if q0.shape == (4,) and q1.shape == (4,):
        n0, n1 = float(q0 @ q0), float(q1 @ q1)
        check_norm2_rows(np.array([n0, n1]))
        a = q0 / np.sqrt(n0)
        b = q1 / np.sqrt(n1)
        if float(a @ b) < 0.0:
            b = -b
        return slerp_fixed(a, b, np.broadcast_to(t, lead))
    r0, r1 = _rows(q0, lead), _rows(q1, lead)
    tr = np.broadcast_to(t, lead).reshape(-1) if t.ndim else t
    n = r0.shape[0]
    out = np.empty((n, 4))
    size = min(n, CHUNK)
    abuf, bbuf, prod = np.empty((4, size)), np.empty((4, size)), np.empty((4, size))
    tmp = np.empty((8, size))
    for s, e in _chunks(n):
        m = e - s
        a = _transposed(r0, abuf, s, e)
        b = _transposed(r1, bbuf, s, e)
        n0, n1, c, sin, omega, cot, k0, k1 = (row[:m] for row in tmp)
        pr = prod[:, :m]
        np.add.reduce(_mul(a, a, pr), axis=0, out=n0)
        check_norm2_rows(n0)
        np.add.reduce(_mul(b, b, pr), axis=0, out=n1)
        check_norm2_rows(n1)
        np.add.reduce(_mul(a, b, pr), axis=0, out=c)
        _sqrt(n0, k0), _div(1.0, k0, k0)
        _sqrt(n1, k1), _div(1.0, k1, k1)
        _mul(c, k0, c), _mul(c, k1, c)  # cos of the 4-D angle, signed
        np.copysign(k1, c, k1)  # shortest path: flip q1 where the dot is negative
        np.abs(c, c)
        np.minimum(c, 1.0, out=c)
        # sin Ω from cos Ω loses digits for tiny Ω, but sin and Ω stay consistent
        # (one atan2), and the weights are insensitive to Ω there: error ~ Ω·δΩ ~ eps.
        _mul(c, c, sin), _sub(1.0, sin, sin), _sqrt(sin, sin)
        np.arctan2(sin, c, omega)
        np.maximum(omega, TINY_ANGLE, out=omega)
        np.maximum(sin, TINY_ANGLE, out=sin)
        _div(c, sin, cot)
        _div(k1, sin, k1)  # weight of q1 = sin(tΩ)/sin Ω/|q1|, signed
        half, tau2, w0, w1 = n0, n1, c, sin  # reuse buffers no longer needed
        _mul(omega, tr[s:e] if t.ndim else tr, half)
        _mul(half, 0.5, half)
        _half_tan_weights(half, cot, tau2, w0, w1)
        _mul(w0, k0, w0)
        _mul(w1, k1, w1)
        _mul(a, w0, a)
        _mul(b, w1, b)
        _add(a, b, a)
        np.copyto(out[s:e], a.T)
    return out.reshape(lead + (4,))
