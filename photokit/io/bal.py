"""The BAL file format (Agarwal, Snavely, Simon, Seitz, Szeliski 2010).

Header ``n_cameras n_points n_observations``; one line per observation ``camera point u v``; then 9
numbers per camera (Rodrigues rotation ``w``, translation ``t``, ``f``, ``k1``, ``k2``) and 3 per point,
one number per line.  Camera model: ``P = R(w) X + t``, ``p = -P[:2] / P[2]``,
``uv = f (1 + k1 |p|^2 + k2 |p|^4) p`` (:class:`photokit.bundle.BALModel`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..bundle import BALModel, Problem
from ..errors import ShapeError

__all__ = ["read_bal", "write_bal"]


def read_bal(path) -> Problem:
    """Read a BAL file (plain text, or ``.bz2``/``.gz`` compressed) into a :class:`Problem`."""
    path = Path(path)
    if path.suffix == ".bz2":
        import bz2

        text = bz2.open(path, "rt").read()
    elif path.suffix == ".gz":
        import gzip

        text = gzip.open(path, "rt").read()
    else:
        text = path.read_text()
    tok = text.split()
    try:
        nc, npnt, no = (int(v) for v in tok[:3])
    except (ValueError, IndexError):
        raise ShapeError(f"{path}: not a BAL file (the header must be 'n_cameras n_points n_observations').") from None
    need = 3 + 4 * no + 9 * nc + 3 * npnt
    if len(tok) < need:
        raise ShapeError(f"{path}: truncated BAL file ({len(tok)} numbers, {need} expected).")
    o = np.array(tok[3:3 + 4 * no], dtype=float).reshape(no, 4)
    rest = np.array(tok[3 + 4 * no:need], dtype=float)
    cams = rest[:9 * nc].reshape(nc, 9)
    pts = rest[9 * nc:].reshape(npnt, 3)
    return Problem(model=BALModel(), cameras=cams, points=pts, cam_idx=o[:, 0].astype(int),
                   pt_idx=o[:, 1].astype(int), obs=o[:, 2:4])


def write_bal(path, problem: Problem, cameras=None, points=None) -> None:
    """Write a BAL problem (optionally with other camera/point values, e.g. the adjusted ones)."""
    cams = problem.cameras if cameras is None else cameras
    pts = problem.points if points is None else points
    lines = [f"{len(cams)} {len(pts)} {problem.n_obs}"]
    lines += [f"{c} {p}     {u:.17g} {v:.17g}" for c, p, (u, v) in zip(problem.cam_idx, problem.pt_idx, problem.obs,
                                                                         strict=True)]
    lines += [f"{v:.17g}" for v in np.asarray(cams).ravel()]
    lines += [f"{v:.17g}" for v in np.asarray(pts).ravel()]
    Path(path).write_text("\n".join(lines) + "\n")
