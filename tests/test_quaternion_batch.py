"""The chunked batch kernels of quatgimbal.quaternion against plain reference formulas.

Batches are larger than one chunk (and not a multiple of it), so chunk boundaries, the
broadcasting paths and the error paths that detect bad rows inside a kernel are covered.
"""

import numpy as np
import pytest

from quatgimbal.quaternion import _batch as _quat_batch
from quatgimbal import quaternion as Q

N = 2 * _quat_batch.CHUNK + 123
RNG = np.random.default_rng(99)


def reference_product(p, q):
    px, py, pz, pw = np.moveaxis(p, -1, 0)
    qx, qy, qz, qw = np.moveaxis(q, -1, 0)
    return np.stack([
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
        pw * qw - px * qx - py * qy - pz * qz,
    ], axis=-1)


def reference_rotate(q, v):
    u = q / np.linalg.norm(q, axis=-1, keepdims=True)
    pure = np.concatenate([v, np.zeros(v.shape[:-1] + (1,))], axis=-1)
    conj = u * np.array([-1.0, -1.0, -1.0, 1.0])
    return reference_product(reference_product(u, pure), conj)[..., :3]


def reference_slerp(q0, q1, t):
    u0 = q0 / np.linalg.norm(q0, axis=-1, keepdims=True)
    u1 = q1 / np.linalg.norm(q1, axis=-1, keepdims=True)
    dot = np.sum(u0 * u1, axis=-1)
    u1 = np.where(dot[..., None] < 0, -u1, u1)
    omega = np.arccos(np.clip(np.abs(dot), -1.0, 1.0))
    sin = np.sin(omega)
    t = np.asarray(t)[..., None] if np.ndim(t) else t
    return (np.sin((1 - t) * omega[..., None]) * u0 + np.sin(t * omega[..., None]) * u1) / sin[..., None]


@pytest.fixture(scope="module")
def batch():
    p = RNG.normal(size=(N, 4))
    q = RNG.normal(size=(N, 4))
    return p, q, RNG.normal(size=(N, 3)), RNG.uniform(-0.5, 1.5, size=N)


def test_multiply_batch_and_broadcasts(batch):
    p, q, _, _ = batch
    np.testing.assert_allclose(Q.multiply(p, q), reference_product(p, q), atol=1e-14)
    np.testing.assert_allclose(Q.multiply(p[5], q), reference_product(p[5], q), atol=1e-14)  # BLAS path
    np.testing.assert_allclose(Q.multiply(p, q[5]), reference_product(p, q[5]), atol=1e-14)
    grid = Q.multiply(p[:30, None], q[None, :20])
    np.testing.assert_allclose(grid, reference_product(p[:30, None], q[None, :20]), atol=1e-14)
    strided = Q.multiply(p[::3], q[::3])
    np.testing.assert_allclose(strided, reference_product(p[::3], q[::3]), atol=1e-14)
    empty = np.zeros((0, 3, 4))
    assert Q.multiply(empty, empty).shape == (0, 3, 4)
    assert Q.rotate(empty, np.zeros((0, 3, 3))).shape == (0, 3, 3)
    assert Q.to_matrix(empty).shape == (0, 3, 3, 3)
    assert Q.slerp(empty, empty, 0.5).shape == (0, 3, 4)


def test_rotate_and_to_matrix_batch(batch):
    _, q, v, _ = batch
    np.testing.assert_allclose(Q.rotate(q, v), reference_rotate(q, v), atol=1e-13)
    np.testing.assert_allclose(Q.rotate(q[7], v), reference_rotate(q[7], v), atol=1e-13)
    np.testing.assert_allclose(Q.rotate(q, v[7]), reference_rotate(q, v[7]), atol=1e-13)
    m = Q.to_matrix(q.reshape(-1, 1, 4))
    assert m.shape == (N, 1, 3, 3)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", m[:, 0], v), reference_rotate(q, v), atol=1e-13)


def test_slerp_batch(batch):
    p, q, _, t = batch
    np.testing.assert_allclose(Q.slerp(p, q, t), reference_slerp(p, q, t), atol=1e-12)
    np.testing.assert_allclose(Q.slerp(p, q, 0.3), reference_slerp(p, q, 0.3), atol=1e-12)
    np.testing.assert_allclose(Q.slerp(p[0], q[0], t), reference_slerp(p[0], q[0], t), atol=1e-12)
    np.testing.assert_allclose(Q.slerp(p[0], q, t), reference_slerp(p[0], q, t), atol=1e-12)
    grid = Q.slerp(p[:4, None], q[:4, None], t[None, :5])
    assert grid.shape == (4, 5, 4)
    np.testing.assert_allclose(grid[2, 3], Q.slerp(p[2], q[2], t[3]), atol=1e-14)


def test_slerp_batch_near_equal_pairs():
    q0 = Q.normalize(RNG.normal(size=(N, 4)))
    tiny = 1e-9 * RNG.normal(size=(N, 4))
    q1 = -Q.normalize(q0 + tiny)
    q1[::2] = -q0[::2]  # exactly opposite signs: the same rotation
    t = RNG.uniform(0, 1, size=N)
    out = Q.slerp(q0, q1, t)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(out[::2], q0[::2], atol=1e-15)
    np.testing.assert_allclose(out, Q.normalize((1 - t[:, None]) * q0 - t[:, None] * q1), atol=1e-15)


def test_kernels_name_a_bad_row_in_a_later_chunk(batch):
    p, q, v, t = batch
    bad = q.copy().reshape(-1, 1, 4)
    bad[N - 5, 0] = 0.0
    for call in (lambda: Q.rotate(bad, v[:, None]), lambda: Q.to_matrix(bad), lambda: Q.slerp(bad, bad, 0.5)):
        with pytest.raises(ValueError, match=rf"^q[01]?\[{N - 5}, 0\]: zero-norm quaternion cannot represent a rotation$"):
            call()
    nan = q.copy()
    nan[N - 2, 1] = np.nan
    for call in (lambda: Q.multiply(p, nan), lambda: Q.rotate(nan, v), lambda: Q.to_matrix(nan),
                 lambda: Q.slerp(p, nan, t), lambda: Q.multiply(p[0], nan)):
        with pytest.raises(ValueError, match=rf"^q1?\[{N - 2}\]: NaN or inf is not allowed"):
            call()
    vinf = v.copy()
    vinf[N - 1, 2] = np.inf
    with pytest.raises(ValueError, match=rf"^v\[{N - 1}\]: NaN or inf is not allowed"):
        Q.rotate(q, vinf)
    with pytest.raises(ValueError, match=rf"^v\[{N - 1}\]: NaN or inf is not allowed"):
        Q.rotate(q[0], vinf)
    with pytest.raises(ValueError, match=r"^q0\[3\]: zero-norm"):
        Q.slerp(np.concatenate([p[:3], np.zeros((1, 4))]), q[:4], 0.5)
