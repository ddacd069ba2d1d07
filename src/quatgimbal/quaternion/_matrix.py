"""Rotation matrices -> quaternions (private; the public function is ``quaternion.from_matrix``).

Shepperd's method: of the four equivalent formulas, use the one built on the largest of
trace, m00, m11, m22 (4w² = 1 + trace, 4x² = 1 + m00 − m11 − m22, ...), so the square root
is never taken of a small, cancelled number and every rotation, 180° turns included, is
recovered to full precision.
"""

from __future__ import annotations

import math

import numpy as np

from ._check import norm2, place


def check_rotation_matrix(m: np.ndarray, name: str, atol: float) -> None:
    """Raise naming the first matrix of ``m`` (..., 3, 3) with |det − 1| or max |MᵀM − I| > atol."""
    gram = np.einsum("...ji,...jk->...ik", m, m)
    gram_err = np.abs(gram - np.eye(3)).max(axis=(-2, -1))
    det_err = np.abs(np.linalg.det(m) - 1.0)
    bad = (gram_err > atol) | (det_err > atol)
    if bad.any():
        index = tuple(np.argwhere(bad)[0]) if bad.ndim else ()
        raise ValueError(
            f"{place(name, index)}: not a rotation matrix (need det = 1 and MᵀM = I within "
            f"{atol:g}; got det = {float(np.linalg.det(m[index])):.6g}, max |MᵀM − I| = "
            f"{float(gram_err[index]):.3g})"
        )


def from_matrix_single(rows, atol):
    """Shepperd's method on one matrix in plain floats; None unless finite and a rotation."""
    (a, b, c), (d, e, f), (g, h, i) = rows
    if not math.isfinite(a + b + c + d + e + f + g + h + i):
        return None
    gram_err = max(abs(a * a + d * d + g * g - 1.0), abs(b * b + e * e + h * h - 1.0),
                   abs(c * c + f * f + i * i - 1.0), abs(a * b + d * e + g * h),
                   abs(a * c + d * f + g * i), abs(b * c + e * f + h * i))
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if not (gram_err <= atol and abs(det - 1.0) <= atol):
        return None
    tr = a + e + i
    if a >= e and a >= i and a >= tr:
        x, y, z, w = 1.0 - tr + 2.0 * a, d + b, g + c, h - f
    elif e >= i and e >= tr:
        x, y, z, w = b + d, 1.0 - tr + 2.0 * e, h + f, c - g
    elif i >= tr:
        x, y, z, w = c + g, f + h, 1.0 - tr + 2.0 * i, d - b
    else:
        x, y, z, w = h - f, c - g, d - b, 1.0 + tr
    k = 1.0 / math.sqrt(x * x + y * y + z * z + w * w)
    return x * k, y * k, z * k, w * k


def shepperd(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) of validated rotation matrices ``m`` (..., 3, 3)."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    choice = np.argmax(np.stack((m00, m11, m22, trace), axis=-1), axis=-1)
    out = np.empty(m.shape[:-2] + (4,))
    # w largest: 4w² = 1 + trace
    out[..., 0] = m[..., 2, 1] - m[..., 1, 2]
    out[..., 1] = m[..., 0, 2] - m[..., 2, 0]
    out[..., 2] = m[..., 1, 0] - m[..., 0, 1]
    out[..., 3] = 1.0 + trace
    for i in range(3):
        sel = choice == i
        if not sel.any():
            continue
        j, k = (i + 1) % 3, (i + 2) % 3
        ms = m[sel]
        part = np.empty((ms.shape[0], 4))
        part[:, i] = 1.0 - trace[sel] + 2.0 * ms[:, i, i]
        part[:, j] = ms[:, j, i] + ms[:, i, j]
        part[:, k] = ms[:, k, i] + ms[:, i, k]
        part[:, 3] = ms[:, k, j] - ms[:, j, k]
        out[sel] = part
    return out / np.sqrt(norm2(out))[..., None]
