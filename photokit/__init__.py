"""photokit -- a textbook workbench for analytical photogrammetry.

The library climbs the ladder of the chapters: :mod:`~photokit.rotation` (ch. 01),
:mod:`~photokit.camera` and :mod:`~photokit.collinearity` (ch. 02), :mod:`~photokit.lsq` on the
adjustment engine :mod:`~photokit.engine` (ch. 03), ... up to :mod:`~photokit.bundle` (ch. 06) and
:mod:`~photokit.rig` (ch. 08).  ``docs/ARCHITECTURE.md`` describes the layers.  Heavy modules are
imported on first use: ``import photokit`` loads no sub-module (every one loads when first reached),
so sympy (``photokit.symbolic``) and matplotlib (``photokit.plot``) are never paid for by it.

>>> import photokit as pk
>>> M = pk.rotation.opk_to_matrix(0.1, 0.2, 0.3)
>>> pk.rotation.is_rotation(M)
True
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# every sub-module is imported on first use: ``import photokit`` costs nothing, which matters to the
# grader (it starts a fresh interpreter per notebook) and to scripts that need one module only
_LAZY = {"camera", "collinearity", "dlt", "engine", "errors", "lsq", "resection", "rotation", "similarity",
         "triangulation", "twoview", "symbolic", "plot", "cli", "grading", "datasets", "bundle", "io", "rig",
         "simulate", "experiment"}

__all__ = [*sorted(_LAZY - {"cli"}), "__version__"]


def __getattr__(name: str):
    if name in _LAZY:
        mod = importlib.import_module(f".{name}", __name__)
        globals()[name] = mod
        return mod
    raise AttributeError(f"module 'photokit' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | _LAZY)
