"""Bundle block adjustment (chapter 06): problem, camera models, Schur-complement solver.

>>> import numpy as np
>>> from photokit.bundle import BALModel, Problem, solve
"""

from .models import (
    DISTORTION_MODELS,
    INTERIOR_NAMES,
    INTERIOR_UNITS,
    BALModel,
    CameraModel,
    CollinearityModel,
    SelfCalibrationModel,
    rotvec_point_jacobian,
)
from .normal import inner_constraint_basis
from .problem import Problem, cost
from .report import Precision, Report, column_labels, design_matrix, precision, report
from .robust import BundleSnooping, RobustBundle, normalized_residuals, snoop_bundle, solve_robust, subset
from .solver import BundleResult, solve

__all__ = ["CameraModel", "DISTORTION_MODELS", "INTERIOR_UNITS", "column_labels",
           "BALModel", "CollinearityModel", "SelfCalibrationModel", "INTERIOR_NAMES",
           "inner_constraint_basis", "rotvec_point_jacobian", "Problem", "BundleResult", "solve", "cost",
           "precision", "Precision", "report", "Report", "design_matrix", "normalized_residuals", "BundleSnooping",
           "snoop_bundle", "solve_robust", "RobustBundle", "subset"]
