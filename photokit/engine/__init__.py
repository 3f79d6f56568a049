"""The adjustment engine: one minimiser for every least-squares adjustment of photokit.

* :class:`SolverOptions` -- what the minimiser is told (method, damping, tolerances, iteration cap);
* :func:`minimise` -- Gauss-Newton, Gauss-Newton-Armijo and Levenberg-Marquardt on any problem that
  linearises itself (:class:`LeastSquaresProblem`) with a pluggable linear step;
* :class:`Summary` and :class:`Termination` -- what happened, and whether the result is a solution
  (converged means stationary);
* :class:`DenseProblem` -- the dense (QR) linear step for small problems;
  :class:`BlockProblem` -- independent 3x3 blocks (batched triangulation);
* :func:`irls` and :func:`iterative_rejection` -- robust reweighting and data snooping, written once
  for :mod:`photokit.lsq` and :mod:`photokit.bundle`.

The bundle's linear step (the Schur-reduced camera system) lives with the bundle,
:mod:`photokit.bundle.solver`.
"""

from __future__ import annotations

from .blocks import BlockProblem
from .dense import DenseLinearisation, DenseProblem, numeric_jacobian, qr_solve, whitener
from .minimiser import LeastSquaresProblem, Linearisation, SingularSystem, minimise
from .options import DAMPINGS, METHODS, SolverOptions
from .robust import IRLSResult, RejectionResult, irls, iterative_rejection, robust_weights
from .summary import Summary, Termination

__all__ = ["SolverOptions", "METHODS", "DAMPINGS", "Summary", "Termination", "minimise", "SingularSystem",
           "Linearisation", "LeastSquaresProblem", "DenseProblem", "DenseLinearisation", "BlockProblem", "qr_solve",
           "whitener", "numeric_jacobian", "irls", "IRLSResult", "iterative_rejection", "RejectionResult",
           "robust_weights"]
