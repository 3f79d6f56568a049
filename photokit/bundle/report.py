"""The quality report of a bundle adjustment (DBAT-style; chapter 06).

Precision comes from the reduced system at the solution (no damping): the camera-side covariance is
``sigma0^2 S^-1``, and each point's is
``sigma0^2 (V_p^-1 + V_p^-1 W_p' S^-1 W_p V_p^-1)`` -- computed block by block, never forming the
full inverse.  With it: point error ellipsoids, ray counts and intersection angles, residual RMS per
image and per point, correlations above a threshold, and check-point differences.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DatumDefectError
from .solver import BundleResult, Problem, _assemble, _reduce, _Structure

__all__ = ["Precision", "precision", "Report", "report", "design_matrix"]


@dataclass(frozen=True, eq=False)
class Precision:
    """``cov_cameras`` (n_images, pc, pc) diagonal blocks and ``cov_full`` (free camera-side params),
    ``cov_points`` (n_points, 3, 3) (zero for fixed points), ``sigma0``, ``free_columns``."""

    cov_cameras: np.ndarray
    cov_full: np.ndarray
    cov_points: np.ndarray
    sigma0: float
    free_columns: np.ndarray

    @property
    def std_cameras(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diagonal(self.cov_cameras, axis1=1, axis2=2), 0))

    @property
    def std_points(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diagonal(self.cov_points, axis1=1, axis2=2), 0))

    def correlation(self) -> np.ndarray:
        d = np.sqrt(np.diag(self.cov_full))
        return self.cov_full / np.outer(d, d)


def precision(problem: Problem, result: BundleResult, *, sigma0: float | None = None) -> Precision:
    """Covariances of the adjusted unknowns (a posteriori ``sigma0`` unless given).

    Raises :class:`DatumDefectError` if the reduced system is singular at the solution (a free
    network has no covariance until a datum is chosen).
    """
    from scipy.linalg import LinAlgError, cho_factor, cho_solve

    st = _Structure(problem)
    _, U, _, V, _, W = _assemble(problem, st, result.cameras, result.points)
    free = st.free_pt
    red = _reduce(problem, st, U, V, W)
    if red is None:
        raise DatumDefectError("a point's normal block is singular at the solution: it is not determined.")
    S, Vinv, Ys, _ = red
    f = st.free_c
    Sf = S[np.ix_(f, f)]
    try:
        cf = cho_factor(Sf, lower=True)
    except LinAlgError:
        raise DatumDefectError(
            "the reduced normal matrix is singular at the solution: the block has a datum defect (a free network). "
            "Choose a datum -- fixed or weighted control, or fixed image parameters -- to get covariances."
        ) from None
    ev = np.linalg.eigvalsh(Sf)
    if ev[0] <= 1e-12 * ev[-1]:
        raise DatumDefectError(
            f"the reduced normal matrix is (numerically) singular (condition {ev[-1] / max(ev[0], 1e-300):.3g}): "
            "the block has a datum defect. Choose a datum to get covariances."
        )
    s0 = result.sigma0 if sigma0 is None else float(sigma0)
    Sinv = cho_solve(cf, np.eye(len(f)))
    cov_full = s0**2 * Sinv
    pc = st.pc
    full = np.zeros((st.nc, st.nc))
    full[np.ix_(f, f)] = cov_full
    cov_c = np.stack([full[i * pc:(i + 1) * pc, i * pc:(i + 1) * pc] for i in range(len(problem.cameras))])
    # points: V^-1 + (Ys' S^-1 Ys) diagonal 3x3 blocks
    Ysf = Ys[f]
    Z = cho_solve(cf, Ysf.toarray())  # (nf, 3P)
    Yd = Ysf.toarray()
    blocks = np.empty((st.n_pt, 3, 3))
    for a in range(3):
        for b in range(3):
            blocks[:, a, b] = np.sum(Yd[:, a::3] * Z[:, b::3], axis=0)
    cov_p = s0**2 * (Vinv + blocks)
    cov_p[~free] = 0.0
    return Precision(cov_cameras=cov_c, cov_full=cov_full, cov_points=cov_p, sigma0=s0, free_columns=f)


def design_matrix(problem: Problem, cameras=None, points=None):
    """The whitened Jacobian of the image observations as a sparse ``(2n, n_cam_params + 3 n_points)``
    matrix, columns ``[cameras..., points...]`` (for ``spy`` plots and teaching)."""
    import scipy.sparse as sp

    _, Jc, JX = problem.evaluate(cameras, points)
    s = 1.0 / problem.sigma
    Jc, JX = Jc * s[:, None, None], JX * s[:, None, None]
    n, pc = len(problem.obs), problem.model.n_params
    rows = np.repeat(np.arange(2 * n).reshape(n, 2, 1), pc + 3, axis=2)
    cc = np.broadcast_to((problem.cam_idx[:, None] * pc + np.arange(pc))[:, None, :], (n, 2, pc))
    first = len(problem.cameras) * pc
    pcol = np.broadcast_to((first + 3 * problem.pt_idx[:, None] + np.arange(3))[:, None, :], (n, 2, 3))
    cols = np.concatenate([cc, pcol], axis=2)
    vals = np.concatenate([Jc, JX], axis=2)
    return sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())),
                         shape=(2 * n, len(problem.cameras) * pc + 3 * len(problem.points)))


@dataclass(frozen=True, eq=False)
class Report:
    """A bundle's quality report; ``str(report)`` is the printout."""

    result: BundleResult
    precision: Precision | None
    rays: np.ndarray
    angles: np.ndarray
    rms_image: np.ndarray
    rms_point: np.ndarray
    high_correlations: list
    check_differences: np.ndarray | None
    ellipsoid_axes: np.ndarray | None
    names: tuple
    estimated: np.ndarray  # (n_points,) bool: points that are unknowns (not fixed)

    def __str__(self):
        r = self.result
        out = ["bundle adjustment report", "=" * 24, str(r), ""]
        est = self.estimated
        out.append(f"estimated points: {int(est.sum())} ({int((~est).sum())} fixed); rays per estimated point: "
                   f"min {self.rays[est].min()}, median {int(np.median(self.rays[est]))}, max {self.rays[est].max()}; "
                   f"intersection angle: min {np.rad2deg(self.angles[est].min()):.2f} deg, "
                   f"median {np.rad2deg(np.median(self.angles[est])):.2f} deg")
        out.append(f"image residual RMS per image (weighted units): min {self.rms_image.min():.4g}, "
                   f"max {self.rms_image.max():.4g}")
        worst = int(np.argmax(np.where(self.estimated, self.rms_point, -1)))
        out.append(f"worst point: {worst} with RMS {self.rms_point[worst]:.4g} over {self.rays[worst]} rays")
        if self.precision is not None:
            sc = self.precision.std_cameras
            out.append("standard deviations of the image parameters (median over images):")
            out.append("  " + ", ".join(f"{n} {v:.3g}" for n, v in zip(self.names, np.median(sc, axis=0), strict=True)))
            sp_ = self.precision.std_points
            free = sp_.sum(axis=1) > 0
            if np.any(free):
                out.append(f"point standard deviations (median X, Y, Z): {np.round(np.median(sp_[free], axis=0), 6)}")
                ax = self.ellipsoid_axes[free]
                out.append(f"point error ellipsoids: largest semi-axis median {np.median(ax[:, 0]):.4g}, "
                           f"max {ax[:, 0].max():.4g}")
            if self.high_correlations:
                out.append(f"{len(self.high_correlations)} correlation(s) above the threshold, e.g. "
                           + "; ".join(f"{a} ~ {b}: {c:+.3f}" for a, b, c in self.high_correlations[:5]))
            else:
                out.append("no correlation between image parameters above the threshold")
        if self.check_differences is not None and len(self.check_differences):
            d = self.check_differences
            rms = np.round(np.sqrt(np.mean(d**2, axis=0)), 4)
            out.append(f"check points ({len(d)}): RMS difference X, Y, Z = {rms}")
        return "\n".join(out)


def report(problem: Problem, result: BundleResult, *, check_points=None, check_X=None,
           correlation_threshold: float = 0.95) -> Report:
    """The quality report: precision (if a datum is defined), rays, intersection angles, residual RMS
    per image and point, correlations above ``correlation_threshold`` and check-point differences
    (``check_points`` indices into the points, ``check_X`` their reference coordinates)."""
    uv, _, _ = problem.evaluate(result.cameras, result.points, jacobians=False)
    r2 = np.sum(((problem.obs - uv) / problem.sigma[:, None]) ** 2, axis=1)
    n_img, n_pt = len(problem.cameras), len(problem.points)
    cnt_i = np.bincount(problem.cam_idx, minlength=n_img)
    cnt_p = np.bincount(problem.pt_idx, minlength=n_pt)
    rms_i = np.sqrt(np.bincount(problem.cam_idx, weights=r2, minlength=n_img) / np.maximum(2 * cnt_i, 1))
    rms_p = np.sqrt(np.bincount(problem.pt_idx, weights=r2, minlength=n_pt) / np.maximum(2 * cnt_p, 1))
    angles = _intersection_angles(problem, result)
    try:
        prec = precision(problem, result)
    except DatumDefectError:
        prec = None
    names = tuple(getattr(problem.model, "names", ()))
    high = []
    axes = None
    if prec is not None:
        C = prec.correlation()
        pc = problem.model.n_params
        lab = [f"{names[j % pc] if names else j % pc}[{j // pc}]" for j in prec.free_columns]
        iu = np.triu_indices(len(C), 1)
        big = np.abs(C[iu]) > correlation_threshold
        high = sorted(((lab[a], lab[b], float(C[a, b])) for a, b in zip(iu[0][big], iu[1][big], strict=True)),
                      key=lambda z: -abs(z[2]))
        axes = np.sqrt(np.maximum(np.linalg.eigvalsh(prec.cov_points)[:, ::-1], 0))
    diffs = None
    if check_points is not None:
        diffs = result.points[np.asarray(check_points)] - np.asarray(check_X, float)
    return Report(result=result, precision=prec, rays=cnt_p, angles=angles, rms_image=rms_i, rms_point=rms_p,
                  high_correlations=high, check_differences=diffs, ellipsoid_axes=axes, names=names,
                  estimated=~problem.fixed_points)


def _intersection_angles(problem: Problem, result: BundleResult) -> np.ndarray:
    """Largest angle between any two rays of each point (from the projection centres), radians."""
    centres = _centres(problem, result.cameras)
    d = result.points[problem.pt_idx] - centres[problem.cam_idx]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    order = np.argsort(problem.pt_idx, kind="stable")
    pt, dd = problem.pt_idx[order], d[order]
    ang = np.zeros(len(problem.points))
    kmax = int(np.bincount(problem.pt_idx).max(initial=1))
    for off in range(1, kmax):
        same = pt[off:] == pt[:-off]
        if not np.any(same):
            break
        c = np.clip(np.sum(dd[off:][same] * dd[:-off][same], axis=1), -1, 1)
        np.maximum.at(ang, pt[off:][same], np.arccos(c))
    return ang


def _centres(problem: Problem, cameras) -> np.ndarray:
    from ..rotation import rotvec_to_matrix
    from .models import BALModel

    if isinstance(problem.model, BALModel):
        R = rotvec_to_matrix(cameras[:, :3])
        return -np.einsum("nji,nj->ni", R, cameras[:, 3:6])  # C = -R' t
    return cameras[:, 3:6].copy()
