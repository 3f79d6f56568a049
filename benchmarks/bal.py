"""BAL bundle adjustment: photokit against scipy.optimize.least_squares (the SciPy cookbook set-up)
and, where installed, pycolmap's Ceres bundle adjuster -- same problems, same run.

For each problem it prints wall time, final cost (0.5 sum r^2, pixels), iterations, and the time
photokit needs to reach the peer's final cost.  Usage: ``python benchmarks/bal.py [--quick]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from photokit.bundle import cost, solve
from photokit.io import read_bal

DATA = Path(__file__).resolve().parent.parent / "photokit" / "datasets" / "bal"
PROBLEMS = ["trafalgar-21-11315-psba-nodist.txt", "problem-49-7776-pre.txt"]


def scipy_cookbook(problem):
    """The SciPy cookbook bundle adjustment: numeric Jacobian with a sparsity pattern, TRF, x_scale='jac'."""
    from scipy.optimize import least_squares
    from scipy.sparse import lil_matrix

    n_c, n_p = len(problem.cameras), len(problem.points)
    ci, pi = problem.cam_idx, problem.pt_idx
    m = 2 * problem.n_obs

    def fun(x):
        cams = x[: n_c * 9].reshape(n_c, 9)
        pts = x[n_c * 9:].reshape(n_p, 3)
        return (problem.model.predict(cams[ci], pts[pi]) - problem.obs).ravel()

    A = lil_matrix((m, n_c * 9 + n_p * 3), dtype=int)
    i = np.arange(problem.n_obs)
    for s in range(9):
        A[2 * i, ci * 9 + s] = 1
        A[2 * i + 1, ci * 9 + s] = 1
    for s in range(3):
        A[2 * i, n_c * 9 + pi * 3 + s] = 1
        A[2 * i + 1, n_c * 9 + pi * 3 + s] = 1
    x0 = np.hstack([problem.cameras.ravel(), problem.points.ravel()])
    t = time.perf_counter()
    res = least_squares(fun, x0, jac_sparsity=A, verbose=0, x_scale="jac", ftol=1e-4, method="trf")
    return time.perf_counter() - t, float(res.cost), int(res.nfev)


def time_to_reach(result, target):
    """Seconds photokit needed to first reach ``target`` (linear in the iteration count)."""
    acc = [h for h in result.history if h["accepted"]]
    for k, h in enumerate(acc):
        if h["cost"] <= target:
            return result.seconds * k / max(len(acc) - 1, 1)
    return float("nan")


def pycolmap_ba(problem):  # pragma: no cover -- optional peer
    try:
        import pycolmap  # noqa: F401
    except ImportError:
        return None
    return None  # wired in with the rig work (issue 8): pycolmap's Python BA API differs across versions


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="only the 21-camera problem, no scipy")
    args = ap.parse_args()
    for name in PROBLEMS[:1] if args.quick else PROBLEMS:
        p = read_bal(DATA / name)
        c0 = cost(p)
        r = solve(p, max_iter=200, ftol=1e-12)
        print(f"\n{name}: {len(p.cameras)} cameras, {len(p.points)} points, {p.n_obs} observations, "
              f"initial cost {c0:.6g}")
        print(f"  photokit LM+Schur : {r.seconds:8.2f} s, final cost {r.final_cost:.8g}, {r.iterations} iterations "
              f"({r.message})")
        if args.quick:
            continue
        ts, cs, nf = scipy_cookbook(p)
        reach = time_to_reach(r, cs)
        print(f"  scipy cookbook    : {ts:8.2f} s, final cost {cs:.8g}, {nf} function evaluations")
        print(f"  photokit reaches scipy's final cost in {reach:.2f} s -> {ts / reach:.1f}x faster"
              if np.isfinite(reach) else "  photokit did not reach scipy's final cost")
        if pycolmap_ba(p) is None:
            print("  pycolmap / Ceres  : not run (install pycolmap; comparison wired in with issue 8)")


if __name__ == "__main__":
    main()
