"""The block-diagonal linear step: many small independent problems solved as one (batched 3x3).

Batched triangulation adjusts every point at once; its normal matrix is block diagonal (one
``k x k`` block per point), so the damped step is a batched solve and the whole batch is one
problem for :func:`photokit.engine.minimise` (one cost: the sum over the points).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import DegenerateConfigurationError
from .minimiser import SingularSystem

__all__ = ["BlockProblem", "BlockLinearisation"]


class BlockLinearisation:
    """Whitened residuals ``r`` (N, m) and Jacobians ``J`` (N, m, k) of N independent blocks."""

    def __init__(self, r: np.ndarray, J: np.ndarray):
        self.r, self.J = r, J
        with np.errstate(over="ignore", invalid="ignore"):
            self.cost = 0.5 * float(np.sum(r * r))
        JT = np.swapaxes(J, 1, 2)
        self.N = JT @ J  # (N, k, k)
        self.g = (JT @ r[:, :, None])[:, :, 0]  # (N, k)

    def diagonal(self) -> np.ndarray:
        return np.diagonal(self.N, axis1=1, axis2=2).ravel()

    def scaled_gradient(self) -> float:
        nr = np.sqrt(2.0 * self.cost)
        if nr == 0:
            return 0.0
        d = np.diagonal(self.N, axis1=1, axis2=2)
        ok = d > 0
        return float(np.max(np.abs(self.g[ok]) / np.sqrt(d[ok]), initial=0.0) / nr)

    def _solve(self, N):
        with np.errstate(all="ignore"):
            det = np.linalg.det(N)
        bad = ~(np.abs(det) > 0) | ~np.isfinite(det)
        if np.any(bad):
            raise SingularSystem(f"the normal block of item {int(np.flatnonzero(bad)[0])} is singular (its rays "
                                 "do not determine it)")
        return np.linalg.solve(N, self.g[:, :, None])[:, :, 0]

    def solve(self, lam: float, D):
        if lam == 0:
            return self._solve(self.N)
        k = self.N.shape[1]
        Nd = self.N.copy()
        Nd[:, np.arange(k), np.arange(k)] += lam * np.asarray(D).reshape(-1, k)
        return self._solve(Nd)

    def predicted_decrease(self, step, lam, D) -> float:
        e = self.r - (self.J @ step[:, :, None])[:, :, 0]
        return self.cost - 0.5 * float(np.sum(e * e))

    def slope(self, step) -> float:
        return -float(np.sum(self.g * step))

    def stationarity(self) -> float:
        rr = 2.0 * self.cost
        if not rr > 0:
            return 0.0
        try:
            d = self._solve(self.N)
        except SingularSystem:
            return float("nan")
        return float(np.sum(self.g * d)) / rr


class BlockProblem:
    """N independent blocks of ``k`` unknowns each, as a :class:`~photokit.engine.LeastSquaresProblem`.

    Parameters
    ----------
    evaluate : ``evaluate(X) -> (r, J)`` with ``X`` (N, k) the estimates, ``r`` (N, m) the whitened
        residuals (observed minus computed) and ``J`` (N, m, k) the whitened Jacobian of the
        *predictions* (``d f / d X``)
    data_norm : the norm of the whitened observations (for the rounding level of an exact fit)
    what : the noun for one block in messages
    """

    def __init__(self, evaluate: Callable, data_norm: float, what: str = "point"):
        self.evaluate, self.data_norm, self.what = evaluate, float(data_norm), what

    def linearise(self, X) -> BlockLinearisation:
        r, J = self.evaluate(X)
        return BlockLinearisation(r, J)

    def cost(self, X) -> float:
        r, _ = self.evaluate(X, jacobians=False)
        with np.errstate(over="ignore", invalid="ignore"):
            return 0.5 * float(np.sum(r * r))

    def retract(self, X, step, t: float = 1.0):
        return X + t * step

    def step_size(self, X, step):
        return float(np.abs(step).max(initial=0.0)), float(np.abs(X).max(initial=0.0))

    def zero_residual(self, cost: float) -> bool:
        return bool(np.sqrt(2.0 * cost) <= 1e3 * np.finfo(float).eps * self.data_norm)

    def singular(self, reason: str, iteration: int, steps: int) -> Exception:
        return DegenerateConfigurationError(f"{reason}; remove the {self.what} or add observations of it.")
