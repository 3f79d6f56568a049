"""photokit -- a textbook workbench for analytical photogrammetry.

The library climbs the ladder of the chapters: :mod:`~photokit.rotation` (ch. 01),
:mod:`~photokit.camera` and :mod:`~photokit.collinearity` (ch. 02), ...  Heavy modules are
imported on first use: ``photokit.symbolic`` (sympy) and ``photokit.plot`` (matplotlib) are never
loaded by ``import photokit``.

>>> import photokit as pk
>>> M = pk.rotation.opk_to_matrix(0.1, 0.2, 0.3)
>>> pk.rotation.is_rotation(M)
True
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

__all__ = ["camera", "collinearity", "dlt", "errors", "lsq", "resection", "rotation", "similarity",
           "triangulation", "twoview", "datasets", "symbolic", "plot", "grading", "__version__"]

# every sub-module is imported on first use: ``import photokit`` costs nothing, which matters to the
# grader (it starts a fresh interpreter per notebook) and to scripts that need one module only
_LAZY = {"camera", "collinearity", "dlt", "errors", "lsq", "resection", "rotation", "similarity", "triangulation",
         "twoview", "symbolic", "plot", "cli", "grading", "datasets"}


def __getattr__(name: str):
    if name in _LAZY:
        mod = importlib.import_module(f".{name}", __name__)
        globals()[name] = mod
        return mod
    raise AttributeError(f"module 'photokit' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | _LAZY)
