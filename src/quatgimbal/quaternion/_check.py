"""Input validation shared by the quaternion functions (private).

Every check raises ``ValueError`` with a message that names the argument, what was
expected and what arrived, and, for a bad element inside a batch, its index, e.g.
``"q: expected shape (..., 4), got (3,)"`` or
``"q[2]: zero-norm quaternion cannot represent a rotation"``.

The happy path costs one reduction over the batch (a sum, or the min/max of the
squared norms that the caller needs anyway); the index of a bad element is only looked
for once a check has failed.
"""

from __future__ import annotations

import numpy as np

F64 = np.dtype(np.float64)

#: |q|² below this cannot be normalised reliably; such a quaternion is "zero-norm".
MIN_NORM2 = 1e-300


def place(name: str, index: tuple[int, ...]) -> str:
    """``"q"`` for a single value, ``"q[2]"`` / ``"q[1, 3]"`` for an element of a batch."""
    return f"{name}[{', '.join(str(int(i)) for i in index)}]" if index else name


def as_float_array(x, name: str) -> np.ndarray:
    """``x`` as a float64 ndarray (no copy when it already is one)."""
    if type(x) is np.ndarray and x.dtype is F64:
        return x
    kind = getattr(getattr(x, "dtype", None), "kind", "f")
    if kind not in "biuf":
        raise ValueError(f"{name}: expected real numbers, got an array of dtype {x.dtype}")
    try:
        return np.asarray(x, dtype=F64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected real numbers, got {type(x).__name__} ({exc})") from None


def as_shaped(x, name: str, size: int, what: str = "") -> np.ndarray:
    """``x`` as float64 (..., size), not yet checked for NaN or inf."""
    arr = as_float_array(x, name)
    if arr.ndim == 0 or arr.shape[-1] != size:
        raise ValueError(f"{name}: expected shape (..., {size}){what}, got {arr.shape}")
    return arr


def as_array(x, name: str, size: int, what: str = "") -> np.ndarray:
    """``x`` as float64 (..., size), finite. ``what`` describes the last axis in messages."""
    arr = as_shaped(x, name, size, what)
    check_finite(arr, name)
    return arr


def all_finite(a: np.ndarray) -> bool:
    """True if ``a`` holds no NaN or inf, in one summation pass (no temporary array).

    A sum that overflows gives a false alarm; callers then look element-wise.
    """
    with np.errstate(invalid="ignore", over="ignore"):
        total = float(np.add.reduce(a, axis=None)) if a.size else 0.0
    return total - total == 0.0  # inf - inf and nan - nan are nan


def check_finite(arr: np.ndarray, name: str, last_axis_is_element: bool = True) -> None:
    """Raise naming the first element (row of the last axis) holding NaN or inf."""
    if all_finite(arr):
        return
    finite = np.isfinite(arr)
    if last_axis_is_element and arr.ndim >= 1:
        finite = finite.all(axis=-1)
    if finite.all():  # the sum overflowed, the values are fine
        return
    index = tuple(np.argwhere(~finite)[0]) if finite.ndim else ()
    value = arr[index] if index or arr.ndim else arr
    shown = value.tolist() if isinstance(value, np.ndarray) else float(value)
    raise ValueError(f"{place(name, index)}: NaN or inf is not allowed, got {shown}")


def check_norm2(n2: np.ndarray, name: str, what: str = "zero-norm quaternion cannot represent a rotation") -> None:
    """Raise naming the first element whose squared norm ``n2`` is ~0 (or overflowed)."""
    if n2.size == 0:
        return
    if float(n2.min()) >= MIN_NORM2 and float(n2.max()) < np.inf:
        return
    bad = ~((n2 >= MIN_NORM2) & (n2 < np.inf))
    index = tuple(np.argwhere(bad)[0]) if bad.ndim else ()
    if n2[index] < MIN_NORM2:
        raise ValueError(f"{place(name, index)}: {what}")
    raise ValueError(f"{place(name, index)}: norm overflows float64; rescale the input")


def norm2(arr: np.ndarray) -> np.ndarray:
    """Squared Euclidean norm over the last axis."""
    return np.einsum("...i,...i->...", arr, arr)


def as_quat(q, name: str) -> np.ndarray:
    """``q`` as a finite float64 array (..., 4)."""
    return as_array(q, name, 4)


def as_rotation(q, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``q`` as a finite, nonzero float64 array (..., 4), and its squared norms (...)."""
    arr = as_array(q, name, 4)
    n2 = norm2(arr)
    check_norm2(n2, name)
    return arr, n2


def as_unit(q, name: str) -> np.ndarray:
    """``q`` validated as a rotation and normalised (a new array)."""
    arr, n2 = as_rotation(q, name)
    return arr / np.sqrt(n2)[..., None]


def as_direction(v, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``v`` as a finite, nonzero float64 array (..., 3) and its norms (...)."""
    arr = as_array(v, name, 3)
    n2 = norm2(arr)
    check_norm2(n2, name, "zero-length vector has no direction")
    return arr, np.sqrt(n2)


def as_scalars(t, name: str) -> np.ndarray:
    """``t`` as a finite float64 array of any shape."""
    arr = as_float_array(t, name)
    check_finite(arr, name, last_axis_is_element=False)
    return arr
