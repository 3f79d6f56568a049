"""Input checks shared by every module (internal).

Each check returns a float64 array and raises a :mod:`photokit.errors` exception whose message
names the argument, what was expected, what came, and what to do.
"""

from __future__ import annotations

import numpy as np

from .errors import NonFiniteError, NotARotationError, ShapeError


def _shape_str(shape) -> str:
    return "(" + ", ".join(str(s) for s in shape) + (",)" if len(shape) == 1 else ")")


def as_float_array(a, name: str) -> np.ndarray:
    """Convert to a float64 array; reject objects that are not numbers."""
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be numeric array-like, got {type(a).__name__}: {exc}") from exc
    return arr


def finite(arr: np.ndarray, name: str) -> np.ndarray:
    if not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise NonFiniteError(
            f"{name} holds {bad} NaN/inf value(s); remove or repair those entries before calling."
        )
    return arr


def points(a, dim: int, name: str, *, allow_single: bool = True) -> tuple[np.ndarray, bool]:
    """Return ``(N, dim)`` float array and whether a single point ``(dim,)`` was given."""
    arr = finite(as_float_array(a, name), name)
    if arr.ndim == 1 and allow_single and arr.shape[0] == dim:
        return arr[None, :], True
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise ShapeError(
            f"{name} must have shape (N, {dim}) (one point per row), got {_shape_str(arr.shape)}; "
            f"reshape with np.reshape(..., (-1, {dim})) if the values are flattened."
        )
    return arr, False


def vector(a, n: int, name: str) -> np.ndarray:
    arr = finite(as_float_array(a, name), name)
    if arr.shape != (n,):
        raise ShapeError(f"{name} must have shape ({n},), got {_shape_str(arr.shape)}.")
    return arr


def scalar(a, name: str, *, positive: bool = False) -> float:
    arr = finite(as_float_array(a, name), name)
    if arr.ndim != 0:
        raise ShapeError(f"{name} must be a scalar, got shape {_shape_str(arr.shape)}.")
    val = float(arr)
    if positive and not val > 0:
        raise ShapeError(f"{name} must be positive, got {val!r}.")
    return val


def angles(a, name: str) -> np.ndarray:
    """Angles: scalar or 1-D batch, finite."""
    arr = finite(as_float_array(a, name), name)
    if arr.ndim > 1:
        raise ShapeError(f"{name} must be a scalar or a 1-D array of angles, got {_shape_str(arr.shape)}.")
    return arr


def matrix3(a, name: str) -> np.ndarray:
    """A ``(3, 3)`` or ``(N, 3, 3)`` finite float array."""
    arr = finite(as_float_array(a, name), name)
    if arr.shape[-2:] != (3, 3) or arr.ndim not in (2, 3):
        raise ShapeError(f"{name} must have shape (3, 3) or (N, 3, 3), got {_shape_str(arr.shape)}.")
    return arr


def rotation(a, name: str, tol: float = 1e-6) -> np.ndarray:
    """A rotation matrix (or batch): orthonormal to ``tol`` with determinant +1."""
    R = matrix3(a, name)
    RtR = np.swapaxes(R, -1, -2) @ R
    err = np.max(np.abs(RtR - np.eye(3)), axis=(-2, -1))
    det = np.linalg.det(R)
    if np.any(err > tol) or np.any(det <= 0):
        worst = float(np.max(err))
        dmin = float(np.min(det))
        what = "has determinant %.6g (a reflection)" % dmin if dmin <= 0 else (
            "is not orthonormal (max |R^T R - I| = %.3g > %.1g)" % (worst, tol)
        )
        raise NotARotationError(
            f"{name} {what}; pass a proper rotation matrix, or re-orthonormalise it "
            "(e.g. photokit.rotation.nearest_rotation)."
        )
    return R


def paired(a, da: int, name_a: str, b, db: int, name_b: str, *, need: int = 0, what: str = "this",
           unit: str = "correspondences"):
    """Two point arrays of one correspondence set: ``(N, da)`` and ``(N, db)``, the same N >= ``need``."""
    from .errors import TooFewPointsError

    A, _ = points(a, da, name_a, allow_single=False)
    B, _ = points(b, db, name_b, allow_single=False)
    if len(A) != len(B):
        raise ShapeError(f"{name_a} and {name_b} must hold the same number of points, got {len(A)} and {len(B)}.")
    if len(A) < need:
        raise TooFewPointsError(f"{what} needs at least {need} {unit}, got {len(A)}.")
    return A, B


def coordinate_weights(weights, n: int, k: int):
    """Weights of ``n`` points with ``k`` coordinates each, given per point ``(n,)``, per coordinate
    ``(n, k)`` or flattened ``(k n,)``; returned flattened point by point (``None`` stays ``None``)."""
    if weights is None:
        return None
    w = finite(as_float_array(weights, "weights"), "weights")
    if w.shape == (n,):
        return np.repeat(w, k)
    if w.shape in ((n, k), (k * n,)):
        return w.ravel()
    raise ShapeError(f"weights must be ({n},) per point, ({n}, {k}) or ({k * n},) per coordinate, got {w.shape}.")


def row_index(index, n_rows: int, what: str = "index") -> np.ndarray:
    """``index`` as int64 row indices (default: every row), checked against ``n_rows``."""
    if index is None:
        return np.arange(n_rows)
    i = np.asarray(index)
    if i.ndim != 1 or (i.size and not np.issubdtype(i.dtype, np.integer)):
        raise ShapeError(f"{what} must be a 1-D array of integer row indices, got shape {i.shape}, dtype {i.dtype}.")
    i = i.astype(np.int64)
    if i.size and (i.min() < 0 or i.max() >= n_rows):
        raise ShapeError(f"{what} refers to a row that does not exist (valid: 0..{n_rows - 1}).")
    return i


def normal_upper_quantile(p, name: str, *, two_sided: bool = False) -> float:
    """``z`` with ``P(Z > z) = p`` (``P(|Z| > z) = p`` if ``two_sided``) for the standard normal ``Z``
    (``statistics.NormalDist``, not ``scipy.stats``: its import costs half a second), accurate for
    tiny ``p``.

    Raises
    ------
    ShapeError : ``p`` is not a probability strictly between 0 and 1 (``name`` says which)
    """
    from statistics import NormalDist

    if not (isinstance(p, (int, float, np.floating)) and 0.0 < float(p) < 1.0):
        raise ShapeError(f"{name} must be a probability strictly between 0 and 1, got {p!r}.")
    return -NormalDist().inv_cdf(float(p) / 2 if two_sided else float(p))
