"""photokit -- a textbook workbench for analytical photogrammetry.

The library climbs the ladder of the chapters: :mod:`~photokit.rotation` (ch. 01),
:mod:`~photokit.camera` and :mod:`~photokit.collinearity` (ch. 02), :mod:`~photokit.lsq` on the
adjustment engine :mod:`~photokit.engine` (ch. 03), ... up to :mod:`~photokit.bundle` (ch. 06) and
:mod:`~photokit.rig` (ch. 08).  ``docs/ARCHITECTURE.md`` describes the layers.  Heavy modules are
imported on first use: ``photokit.symbolic`` (sympy) and ``photokit.plot`` (matplotlib) are never
loaded by ``import photokit``; ``photokit.bundle``, ``.io``, ``.rig``, ``.simulate``,
``.experiment``, ``.datasets`` and ``.grading`` load when first reached.

>>> import photokit as pk
>>> M = pk.rotation.opk_to_matrix(0.1, 0.2, 0.3)
>>> pk.rotation.is_rotation(M)
True
"""

from __future__ import annotations

import importlib

from . import camera, collinearity, dlt, engine, errors, lsq, resection, rotation, similarity, triangulation, twoview

__version__ = "0.1.0"

# imported on first use: sympy (symbolic), matplotlib (plot), and the larger layers
_LAZY = {"symbolic", "plot", "cli", "grading", "datasets", "bundle", "io", "rig", "simulate", "experiment"}

__all__ = ["camera", "collinearity", "dlt", "engine", "errors", "lsq", "resection", "rotation", "similarity",
           "triangulation", "twoview", *sorted(_LAZY - {"cli"}), "__version__"]


def __getattr__(name: str):
    if name in _LAZY:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'photokit' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | _LAZY)
