"""What the minimiser reports: :class:`Summary` with a :class:`Termination` reason."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

__all__ = ["Termination", "Summary"]


class Termination(str, Enum):
    """Why the iterations ended (``Solver::Summary::termination_type`` in Ceres).

    ``GRADIENT_TOLERANCE``, ``FUNCTION_TOLERANCE`` and ``PARAMETER_TOLERANCE`` name the test that
    stopped the iterations; whether the estimate is a solution is :attr:`Summary.converged`, decided by
    the stationarity test alone.  ``ITERATION_CAP``: ``max_iter`` reached.  ``NO_DECREASE``: no step
    (however damped, or along the line search) decreases the cost.  ``DIVERGED``: undamped steps
    increased the cost repeatedly or made it non-finite.  ``ZERO_RESIDUAL``: the residuals vanished to
    rounding (an exact fit).
    """

    GRADIENT_TOLERANCE = "gradient tolerance"
    FUNCTION_TOLERANCE = "function tolerance"
    PARAMETER_TOLERANCE = "parameter tolerance"
    ITERATION_CAP = "iteration cap"
    NO_DECREASE = "no decreasing step"
    DIVERGED = "diverged"
    ZERO_RESIDUAL = "zero residual"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True, eq=False)
class Summary:
    """How an adjustment went.

    Attributes
    ----------
    method : the method's name
    initial_cost, final_cost : ``0.5 v'Pv`` (plus priors) at the start and at the end -- the one cost
        definition of every photokit adjustment (the BAL/Ceres convention)
    iterations : iterations that moved the estimate (accepted steps; LM's rejected trial steps are in
        ``history`` with ``accepted=False``)
    termination : the :class:`Termination` reason
    converged : the final estimate passed the stationarity test (see ``stationarity``)
    stationarity : ``s = sqrt(g'N^+g / v'Pv)`` at the final estimate; ``s^2`` is the relative decrease
        of the cost a full Gauss-Newton step would still give (``nan`` if it could not be computed)
    message : a sentence for people: what happened and, when not converged, what to try
    history : one dict per iteration (``iteration, cost, lambda, step, t, accepted``)
    seconds : wall time of the minimisation
    """

    method: str
    initial_cost: float
    final_cost: float
    iterations: int
    termination: Termination
    converged: bool
    stationarity: float
    message: str
    history: tuple
    seconds: float

    def __str__(self) -> str:
        state = "converged" if self.converged else "NOT converged"
        return (f"{self.method}: {state} after {self.iterations} iteration(s), stopped by {self.termination}: "
                f"{self.message}\n  cost {self.initial_cost:.10g} -> {self.final_cost:.10g} (0.5 v'Pv); "
                f"stationarity {self.stationarity:.3g}; {self.seconds:.3f} s")
