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
from .normal import Structure, assemble, bordered, columns, inner_constraint_basis, reduce
from .problem import Problem
from .solver import BundleResult

__all__ = ["Precision", "precision", "Report", "report", "design_matrix"]


@dataclass(frozen=True, eq=False)
class Precision:
    """``cov_cameras`` (n_images, pc, pc) diagonal blocks, ``cov_shared`` (n_shared, ps, ps) those of
    the shared rows (interior orientations, rig relative orientations), ``cov_full`` (free
    camera-side params, in the order ``free_columns`` of ``[cameras.ravel(), shared.ravel()]``),
    ``cov_points`` (n_points, 3, 3) (zero for fixed points), ``sigma0``."""

    cov_cameras: np.ndarray
    cov_full: np.ndarray
    cov_points: np.ndarray
    sigma0: float
    free_columns: np.ndarray
    cov_shared: np.ndarray | None = None

    @property
    def std_cameras(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diagonal(self.cov_cameras, axis1=1, axis2=2), 0))

    @property
    def std_shared(self) -> np.ndarray | None:
        if self.cov_shared is None:
            return None
        return np.sqrt(np.maximum(np.diagonal(self.cov_shared, axis1=1, axis2=2), 0))

    @property
    def std_points(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diagonal(self.cov_points, axis1=1, axis2=2), 0))

    def correlation(self) -> np.ndarray:
        d = np.sqrt(np.diag(self.cov_full))
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.cov_full / np.outer(d, d)


def precision(problem: Problem, result: BundleResult, *, sigma0: float | None = None) -> Precision:
    """Covariances of the adjusted unknowns (a posteriori ``sigma0`` unless given).

    With ``result.datum == "inner"`` the covariances are those of the inner-constraint datum: the
    reduced system is bordered by the constraints and inverted (its Schur complement structure is
    kept, so point blocks are still ``V^-1 + V^-1 W~' S~^-1 W~ V^-1`` with ``W~ = [W; G']``).

    Raises :class:`DatumDefectError` if the reduced system is singular at the solution (a free
    network has no covariance until a datum is chosen).
    """
    from scipy.linalg import LinAlgError, cho_factor, cho_solve

    st = Structure(problem)
    _, U, _, V, _, W = assemble(problem, st, result.cameras, result.points, result.shared)
    free = st.free_pt
    red = reduce(problem, st, U, V, W)
    if red is None:
        raise DatumDefectError("a point's normal block is singular at the solution: it is not determined.")
    S, Vinv, Ys, _ = red
    f = st.free_c
    nf = len(f)
    Sf = S[np.ix_(f, f)]
    s0 = result.sigma0 if sigma0 is None else float(sigma0)
    Ysf = Ys[f].toarray()
    if result.datum == "inner":
        G = inner_constraint_basis(result.points, free)
        E, H = bordered(st, W @ Vinv[st.o_pt], Vinv, G)
        K = np.block([[Sf, -E[f]], [-E[f].T, -H]])
        ev = np.abs(np.linalg.eigvalsh(K))
        if ev.min() <= 1e-13 * ev.max():
            raise DatumDefectError("the reduced system bordered by the inner constraints is singular: more than the "
                                   "7-parameter datum defect is missing (an undetermined unknown).")
        Kinv = np.linalg.inv(K)
        cov_full = s0**2 * Kinv[:nf, :nf]
        # W~ V^-1 rows for the constraints: G' V^-1 (7, 3P)
        GV = np.einsum("nki,nkl->inl", G, Vinv).reshape(7, -1)
        Yt = np.vstack([Ysf, GV])
        Z = Kinv @ Yt
    else:
        try:
            cf = cho_factor(Sf, lower=True)
        except LinAlgError:
            raise DatumDefectError(
                "the reduced normal matrix is singular at the solution: the block has a datum defect (a free "
                "network). Choose a datum -- fixed or weighted control, fixed image parameters, or "
                "solve(..., datum='inner') -- to get covariances."
            ) from None
        ev = np.linalg.eigvalsh(Sf)
        if ev[0] <= 1e-12 * ev[-1]:
            raise DatumDefectError(
                f"the reduced normal matrix is (numerically) singular (condition {ev[-1] / max(ev[0], 1e-300):.3g}): "
                "the block has a datum defect. Choose a datum (or solve(..., datum='inner')) to get covariances."
            )
        cov_full = s0**2 * cho_solve(cf, np.eye(nf))
        Yt = Ysf
        Z = cho_solve(cf, Ysf)  # (nf, 3P)
    pc, ps = st.pc, st.ps
    full = np.zeros((st.nc, st.nc))
    full[np.ix_(f, f)] = cov_full
    cov_c = np.stack([full[i * pc:(i + 1) * pc, i * pc:(i + 1) * pc] for i in range(len(problem.cameras))])
    cov_s = None
    if ps:
        cov_s = np.stack([full[st.n0 + i * ps:st.n0 + (i + 1) * ps, st.n0 + i * ps:st.n0 + (i + 1) * ps]
                          for i in range(len(problem.shared))])
    # points: V^-1 + (Y' S^-1 Y) diagonal 3x3 blocks
    blocks = np.empty((st.n_pt, 3, 3))
    for a in range(3):
        for b in range(3):
            blocks[:, a, b] = np.sum(Yt[:, a::3] * Z[:, b::3], axis=0)
    cov_p = s0**2 * (Vinv + blocks)
    cov_p[~free] = 0.0
    return Precision(cov_cameras=cov_c, cov_full=cov_full, cov_points=cov_p, sigma0=s0, free_columns=f,
                     cov_shared=cov_s)


def design_matrix(problem: Problem, cameras=None, points=None, shared=None, *, unknowns_only: bool = False):
    """The whitened Jacobian of the image observations as a sparse ``(2n, n_cam_side + 3 n_points)``
    matrix, columns ``[cameras..., shared..., points...]`` (for ``spy`` plots and teaching);
    ``unknowns_only`` drops the columns of fixed parameters and points (e.g. the rig's reference
    camera, whose relative orientation is the identity)."""
    import scipy.sparse as sp

    _, Jc, JX = problem.evaluate(cameras, points, shared)
    s = 1.0 / problem.sigma
    Jc, JX = Jc * s[:, None, None], JX * s[:, None, None]
    cols_c, nc, fixed = columns(problem)
    n, q = len(problem.obs), cols_c.shape[1]
    rows = np.repeat(np.arange(2 * n).reshape(n, 2, 1), q + 3, axis=2)
    cc = np.broadcast_to(cols_c[:, None, :], (n, 2, q))
    first = nc
    pcol = np.broadcast_to((first + 3 * problem.pt_idx[:, None] + np.arange(3))[:, None, :], (n, 2, 3))
    cols = np.concatenate([cc, pcol], axis=2)
    vals = np.concatenate([Jc, JX], axis=2)
    A = sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=(2 * n, nc + 3 * len(problem.points)))
    if unknowns_only:
        keep = np.flatnonzero(np.r_[~fixed, np.repeat(~problem.fixed_points, 3)])
        A = A[:, keep]
    return A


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
    shared_table: list | None = None  # per shared row: (name, value, std, t, significant) of its free parameters
    shared_correlation: np.ndarray | None = None  # (n_shared, ps, ps) correlations within each shared row
    shared_names: tuple = ()

    def shared_lines(self) -> list:
        """The interior (or rig) parameters with standard deviation, ``t = |value| / std`` and
        whether they are significant (``t`` above the two-sided 95 % quantile of Student's t)."""
        out = []
        for k, rows in enumerate(self.shared_table or []):
            out.append(f"shared row {k} (e.g. camera {k}): parameter, value, std, t, significant at 5 %")
            for name, val, sd, t, sig in rows:
                out.append(f"  {name:8s} {val:+.6e}  {sd:.3e}  t = {t:8.2f}  {'yes' if sig else 'NO'}")
            C = self.shared_correlation[k]
            free = [i for i, n in enumerate(self.shared_names) if n in {r[0] for r in rows}]
            if len(free) > 1:
                out.append("  correlations: " + "  ".join(self.shared_names[i] for i in free))
                for i in free:
                    out.append(f"  {self.shared_names[i]:8s} " + " ".join(f"{C[i, j]:+.2f}" for j in free))
        return out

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
        if self.shared_table:
            out += self.shared_lines()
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
    uv, _, _ = problem.evaluate(result.cameras, result.points, result.shared, jacobians=False)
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
    sh_names = tuple(getattr(problem.model, "shared_names", ()))
    table, shcorr = None, None
    if prec is not None:
        C = prec.correlation()
        pc = problem.model.n_params
        n0 = len(problem.cameras) * pc
        ps = problem.shared.shape[1] if problem.shared.size else 1

        def label(j):
            if j < n0:
                return f"{names[j % pc] if names else j % pc}[{j // pc}]"
            i = j - n0
            return f"{sh_names[i % ps] if sh_names else i % ps}[shared {i // ps}]"

        lab = [label(j) for j in prec.free_columns]
        iu = np.triu_indices(len(C), 1)
        big = np.abs(C[iu]) > correlation_threshold
        high = sorted(((lab[a], lab[b], float(C[a, b])) for a, b in zip(iu[0][big], iu[1][big], strict=True)),
                      key=lambda z: -abs(z[2]))
        axes = np.sqrt(np.maximum(np.linalg.eigvalsh(prec.cov_points)[:, ::-1], 0))
        if prec.cov_shared is not None:
            from scipy.stats import t as student

            tq = float(student.ppf(0.975, max(result.redundancy, 1)))
            shared = result.shared if result.shared is not None else problem.shared
            sd = prec.std_shared
            table = []
            shcorr = np.zeros_like(prec.cov_shared)
            for k in range(len(shared)):
                rows = []
                for i in np.flatnonzero(~problem.fixed_shared[k]):
                    tv = abs(shared[k, i]) / sd[k, i] if sd[k, i] > 0 else np.inf
                    rows.append((sh_names[i] if sh_names else str(i), float(shared[k, i]), float(sd[k, i]), float(tv),
                                 bool(tv > tq)))
                table.append(rows)
                d = np.sqrt(np.maximum(np.diag(prec.cov_shared[k]), 0))
                with np.errstate(invalid="ignore", divide="ignore"):
                    shcorr[k] = np.where(np.outer(d, d) > 0, prec.cov_shared[k] / np.outer(d, d), 0.0)
    diffs = None
    if check_points is not None:
        diffs = result.points[np.asarray(check_points)] - np.asarray(check_X, float)
    return Report(result=result, precision=prec, rays=cnt_p, angles=angles, rms_image=rms_i, rms_point=rms_p,
                  high_correlations=high, check_differences=diffs, ellipsoid_axes=axes, names=names,
                  estimated=~problem.fixed_points, shared_table=table, shared_correlation=shcorr, shared_names=sh_names)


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
