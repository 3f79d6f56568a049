r"""Bundle adjustment: the minimiser's loop on the bundle problem (chapter 06).

The normal equations of the linearised bundle, with camera-side unknowns ``c`` and points ``p``
(Schindler eqs. 30-32),

.. math::
    \begin{bmatrix} U & W \\ W^\top & V \end{bmatrix}
    \begin{bmatrix} \delta c \\ \delta p \end{bmatrix} =
    \begin{bmatrix} g_c \\ g_p \end{bmatrix},

have a block-diagonal ``V`` (one 3x3 block per point), so the points are eliminated -- the *reduced
camera system* ``(U - W V^{-1} W^\top)\,\delta c = g_c - W V^{-1} g_p`` -- solved by Cholesky,
and the points recovered by back-substitution ``\delta p = V^{-1}(g_p - W^\top \delta c)``.
Everything is assembled from per-observation blocks with vectorised numpy.

Damping: Levenberg-Marquardt adds ``lambda diag`` to ``U`` and ``V`` (the free network of the CRO
paper is solved this way); Gauss-Newton (``lambda = 0``) and Gauss-Newton with an Armijo line
search are there for the damping comparison of Borlin & Grussenmeyer.  Without damping, a datum
defect (no control, nothing fixed) makes the reduced system singular: this is reported as
:class:`~photokit.errors.DatumDefectError`, saying which datum to choose.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..errors import ConvergenceError, DatumDefectError, ShapeError
from .linear import schur_step
from .normal import Structure, assemble, inner_constraint_basis, reduce_fast
from .problem import Problem, cost

__all__ = ["Problem", "BundleResult", "solve", "cost"]


@dataclass(frozen=True, eq=False)
class BundleResult:
    """Result of :func:`solve`: the adjusted parameters and how the adjustment went.

    ``sigma0`` is the root of the reference variance ``sqrt(v'Pv / r)`` (CRO eq. 9, with the weights
    of the observations); ``history`` holds one dict per iteration (cost, lambda, step, accepted).
    ``shared`` holds the adjusted shared rows (interior orientations, rig relative orientations).
    """

    cameras: np.ndarray
    points: np.ndarray
    initial_cost: float
    final_cost: float
    sigma0: float
    redundancy: int
    n_unknowns: int
    iterations: int
    converged: bool
    message: str
    history: tuple
    seconds: float
    method: str
    reduced: np.ndarray | None = None  # the undamped reduced normal matrix (free camera-side params) at the solution
    shared: np.ndarray | None = None
    datum: str = "given"

    def __str__(self):
        return (f"bundle adjustment ({self.method}): {self.iterations} iterations, "
                f"{'converged' if self.converged else 'NOT converged'} ({self.message})\n"
                f"  cost {self.initial_cost:.6g} -> {self.final_cost:.6g} (0.5 sum (r/sigma)^2); "
                f"sigma0 = {self.sigma0:.6g}, redundancy {self.redundancy}, {self.n_unknowns} unknowns; "
                f"{self.seconds:.2f} s")


def _split(st, x):
    return x[:st.n0].reshape(-1, st.pc), x[st.n0:].reshape(-1, st.ps) if st.ps else np.zeros((0, 0))


def solve(problem: Problem, *, method: str = "lm", max_iter: int = 100, ftol: float = 1e-10, xtol: float = 1e-12,
          gtol: float = 1e-12, lambda0: float = 1e-4, damping: str = "marquardt", datum: str | None = None,
          verbose: bool = False, on_failure: str = "return") -> BundleResult:
    """Adjust ``problem`` (its parameters are not modified; the result holds the new ones).

    Parameters
    ----------
    method : ``"lm"``, ``"gn"`` or ``"gn-armijo"``
    ftol : stop when the relative decrease of the cost is below ``ftol``
    xtol : stop when the largest update, relative to the parameters' magnitude, is below ``xtol``
    gtol : stop when the largest gradient component is below ``gtol`` times the cost
    datum : ``None`` -- the datum is what the problem fixes or weights (control, fixed parameters,
        priors) or, with ``"lm"``, the damping (free network); ``"inner"`` -- inner constraints on
        the object points (minimum norm of their corrections: 3 translations, 3 rotations, scale),
        which needs a block without control
    on_failure : ``"return"`` (flagged result) or ``"raise"`` (:class:`ConvergenceError`) when the
        iteration cap is reached

    Raises
    ------
    DatumDefectError : without damping the reduced system is singular (choose a datum)
    """
    if method not in ("lm", "gn", "gn-armijo"):
        raise ShapeError(f"method must be 'lm', 'gn' or 'gn-armijo', got {method!r}.")
    if datum not in (None, "inner"):
        raise ShapeError(f"datum must be None or 'inner', got {datum!r}.")
    if datum == "inner" and (problem.fixed_points.any() or len(problem.prior_points) or len(problem.prior_images)):
        raise ShapeError("datum='inner' defines the datum by inner constraints; the problem also has control points "
                         "or priors, which define one too. Choose one: remove the control (free network) or use "
                         "datum=None.")
    t0 = time.perf_counter()
    if not problem.shared.size and problem.n_obs and np.any(problem.cam_idx[1:] < problem.cam_idx[:-1]):
        # the same problem with its observations sorted by image (U is then one GEMM per image)
        srt = np.argsort(problem.cam_idx, kind="stable")
        problem = problem.replace(cam_idx=problem.cam_idx[srt], pt_idx=problem.pt_idx[srt], obs=problem.obs[srt],
                                  sigma=problem.sigma[srt])
    st = Structure(problem)
    cams, pts, shr = problem.cameras.copy(), problem.points.copy(), problem.shared.copy()
    c0 = cost(problem, cams, pts, shr)
    cur = c0
    lam = lambda0 if method == "lm" else 0.0
    nu = 2.0
    history = [{"iteration": 0, "cost": cur, "lambda": lam, "step": np.nan, "accepted": True}]
    converged, message = False, f"iteration cap of {max_iter} reached"
    it = 0
    Sf = None
    G = inner_constraint_basis(pts, st.free_pt) if datum == "inner" else None
    r, U, gc, V, gp, W = assemble(problem, st, cams, pts, shr)
    for it in range(1, max_iter + 1):
        grad = max(np.abs(gc[st.free_c]).max(initial=0.0), np.abs(gp[st.free_pt]).max(initial=0.0))
        if grad <= gtol * max(cur, 1e-300):
            converged, message = True, f"gradient below gtol = {gtol:g}"
            it -= 1
            break
        while True:
            out, why = schur_step(problem, st, U, gc, V, gp, W, lam, damping == "marquardt", G)
            if out is None:
                if method != "lm" and it > 1:
                    raise ConvergenceError(
                        f"{method}: {why} at iteration {it}, after {it - 1} undamped step(s) from the initial values "
                        f"(cost {cur:.6g}): the iterations diverged. Use better initial values or method='lm'."
                    )
                if method != "lm":
                    raise DatumDefectError(
                        f"{why} at iteration {it} without damping: the block has a datum defect or an undetermined "
                        "unknown. Choose a datum -- fix or weight control points (7 or more coordinates), fix the "
                        "pose of one image and one more coordinate (dependent relative orientation), use "
                        "datum='inner' (inner constraints), or method='lm' for a free network."
                    )
                lam = max(lam * nu, 1e-8)
                nu *= 2
                if lam > 1e16:
                    raise ConvergenceError("Levenberg-Marquardt: the damped system stayed singular (lambda > 1e16).")
                continue
            dc, dp, Sf = out
            dcam, dsh = _split(st, dc)
            t = 1.0
            new_c, new_p, new_s = cams + dcam, pts + dp, shr + dsh
            new_cost = cost(problem, new_c, new_p, new_s)
            if method == "gn-armijo":
                slope = -float(gc @ dc + gp[st.free_pt].ravel() @ dp[st.free_pt].ravel())
                while not (np.isfinite(new_cost) and new_cost <= cur + 1e-4 * t * slope) and t > 1e-10:
                    t *= 0.5
                    new_c, new_p, new_s = cams + t * dcam, pts + t * dp, shr + t * dsh
                    new_cost = cost(problem, new_c, new_p, new_s)
            if method != "lm":
                accepted = bool(np.isfinite(new_cost))
                break
            # gain ratio against the decrease the damped linear model predicts
            pred = 0.5 * float(dc @ gc + dp.ravel() @ gp.ravel()) + 0.5 * _damped_term(U, V, dc, dp, lam, damping)
            rho = (cur - new_cost) / pred if pred > 0 else -1.0
            if np.isfinite(new_cost) and rho > 0:
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                accepted = True
                break
            history.append({"iteration": it, "cost": new_cost, "lambda": lam, "step": float(np.abs(dc).max()),
                            "accepted": False})
            if pred <= 1e-15 * cur:
                accepted = False
                break
            lam *= nu
            nu *= 2.0
            if lam > 1e16:
                accepted = False
                break
        if not accepted:
            converged, message = True, "no step decreases the cost beyond rounding (converged)"
            break
        step = max(np.abs(t * dc).max(initial=0.0), np.abs(t * dp).max(initial=0.0))
        scale = max(np.abs(cams).max(initial=0.0), np.abs(pts).max(initial=0.0), np.abs(shr).max(initial=0.0), 1.0)
        dcost = cur - new_cost
        cams, pts, shr, cur = new_c, new_p, new_s, new_cost
        history.append({"iteration": it, "cost": cur, "lambda": lam, "step": step, "accepted": True})
        if verbose:
            print(f"iteration {it:3d}: cost {cur:.10g}, lambda {lam:.3g}, step {step:.3g}")
        if not np.isfinite(cur):
            raise ConvergenceError(f"the bundle diverged at iteration {it}: the cost is not finite.")
        if G is not None:
            G = inner_constraint_basis(pts, st.free_pt)
        r, U, gc, V, gp, W = assemble(problem, st, cams, pts, shr)
        if abs(dcost) <= ftol * max(cur, 1e-300):
            converged, message = True, f"relative cost change below ftol = {ftol:g}"
            break
        if step <= xtol * scale:
            converged, message = True, f"parameter change below xtol = {xtol:g}"
            break
    if not converged and on_failure == "raise":
        raise ConvergenceError(f"bundle adjustment did not converge: {message} (cost {cur:.6g}).")
    # the undamped reduced system at the solution (its null space is the datum defect, if any)
    reduced = reduce_fast(st, U, V, W, gc, gp)
    Sf = None if reduced is None else reduced[0][np.ix_(st.free_c, st.free_c)]
    red = problem.redundancy
    if datum == "inner":
        red += 7  # the seven constraints are equations too: the free network's defect is not unknowns
    sigma0 = float(np.sqrt(2 * cur / red)) if red > 0 else float("nan")
    return BundleResult(cameras=cams, points=pts, initial_cost=c0, final_cost=cur, sigma0=sigma0, redundancy=red,
                        n_unknowns=problem.n_unknowns, iterations=it, converged=converged, message=message,
                        history=tuple(history), seconds=time.perf_counter() - t0,
                        method={"lm": "Levenberg-Marquardt", "gn": "Gauss-Newton",
                                "gn-armijo": "Gauss-Newton-Armijo"}[method], reduced=Sf,
                        shared=shr if problem.shared.size else None, datum="inner" if datum == "inner" else "given")


def _damped_term(U, V, dc, dp, lam, damping):
    if lam == 0:
        return 0.0
    if damping == "marquardt":
        dU = np.diag(U)
        dV = np.diagonal(V, axis1=1, axis2=2)
        return lam * float(np.sum(dU * dc**2) + np.sum(dV * dp**2))
    return lam * float(np.sum(dc**2) + np.sum(dp**2))
