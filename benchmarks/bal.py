"""BAL bundle adjustment: photokit against pycolmap's Ceres bundle adjuster (where installed) and
scipy.optimize.least_squares (the SciPy cookbook set-up) -- same problems, same run.

Both photokit and Ceres stop by Ceres's default rule, set explicitly on both: function tolerance
1e-6, parameter tolerance 1e-8, gradient tolerance 1e-10 (``benchmarks/_colmap.py``;
pycolmap's own defaults -- function tolerance 0, gradient tolerance 1e-4 -- would run it by
another rule).  Ceres runs with COLMAP's automatic linear solver (DENSE_SCHUR here) and with one and
with two threads; the faster is the peer's time.  For each problem it prints wall time, final cost
(0.5 sum r^2, pixels), iterations and the ratio photokit / Ceres.  Usage:
``python benchmarks/bal.py [--quick]``.

BLAS runs single-threaded (``OPENBLAS_NUM_THREADS=1``, set before numpy is imported;
docs/ARCHITECTURE.md: the many small products gain nothing from BLAS threads); photokit runs with
``num_threads`` 1 and 2 (its own parts of the normal equations at once), and, as for Ceres, the
faster is its time.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from photokit.bundle import cost, solve  # noqa: E402
from photokit.io import read_bal  # noqa: E402

DATA = Path(__file__).resolve().parent.parent / "photokit" / "datasets" / "bal"
PROBLEMS = ["trafalgar-21-11315-psba-nodist.txt.bz2", "problem-49-7776-pre.txt.bz2"]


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


_D = np.diag([1.0, -1.0, -1.0])


def pycolmap_ba(problem, threads=2):  # pragma: no cover -- optional peer
    """pycolmap's (Ceres) bundle adjuster on the same problem; ``None`` if pycolmap is not installed.

    BAL's camera looks along -z (``p = -P/P_z``); COLMAP's along +z and it zeroes the residual of a
    point behind a camera.  The same camera in COLMAP's terms: ``R' = diag(1, -1, -1) R``,
    ``t' = diag(1, -1, -1) t``, observations ``(u, -v)``, model RADIAL ``(f, 0, 0, k1, k2)``.  The
    solution is mapped back and re-scored with photokit's residual (the plain BAL objective).
    Returns ``(seconds, cost, points_behind, iterations)``.
    """
    try:
        import pycolmap
    except ImportError:
        return None
    from _colmap import add_tracks, adjust, ba_options

    from photokit.rotation import matrix_to_rotvec, rotvec_to_matrix

    rec = pycolmap.Reconstruction()
    kp_index = np.zeros(problem.n_obs, int)
    for i, c in enumerate(problem.cameras):
        cam = pycolmap.Camera(model="RADIAL", width=4000, height=4000, params=[c[6], 0.0, 0.0, c[7], c[8]],
                              camera_id=i + 1)
        rec.add_camera_with_trivial_rig(cam)
        rows = np.flatnonzero(problem.cam_idx == i)
        kp_index[rows] = np.arange(len(rows))
        img = pycolmap.Image(name=str(i), keypoints=np.column_stack([problem.obs[rows, 0], -problem.obs[rows, 1]]),
                             camera_id=i + 1, image_id=i + 1)
        rec.add_image_with_trivial_frame(img, pycolmap.Rigid3d(np.hstack([_D @ rotvec_to_matrix(c[:3]),
                                                                          (_D @ c[3:6])[:, None]])))
    add_tracks(pycolmap, rec, problem.cam_idx, problem.pt_idx, kp_index, problem.points)
    opts = ba_options(pycolmap, threads, intrinsics=True)
    dt, its, _ = adjust(pycolmap, rec, opts)
    cams, pts = problem.cameras.copy(), problem.points.copy()
    for i in range(len(cams)):
        im = rec.image(i + 1)
        cfw = im.cam_from_world() if callable(im.cam_from_world) else im.cam_from_world
        M = cfw.matrix()
        prm = rec.camera(i + 1).params
        cams[i] = np.r_[matrix_to_rotvec(_D @ M[:, :3]), _D @ M[:, 3], prm[0], prm[3], prm[4]]
    for k, pid in enumerate(sorted(rec.point3D_ids())):
        pts[k] = rec.point3D(pid).xyz
    R = rotvec_to_matrix(cams[problem.cam_idx, :3])
    z = np.einsum("nij,nj->ni", R, pts[problem.pt_idx])[:, 2] + cams[problem.cam_idx, 5]
    behind = int(np.unique(problem.pt_idx[z > 0]).size)  # BAL's cameras look along -z
    return dt, cost(problem, cams, pts), behind, its


RULE = {"ftol": 1e-6, "xtol": 1e-8, "gtol": 1e-10}  # Ceres's default stopping rule


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="only the 21-camera problem, no scipy")
    args = ap.parse_args()
    for name in PROBLEMS[:1] if args.quick else PROBLEMS:
        p = read_bal(DATA / name)
        c0 = cost(p)
        solve(p, max_iter=1)  # warm-up: the first call in a process pays scipy's imports (pycolmap's is paid too)
        runs = [solve(p, max_iter=200, num_threads=threads, **RULE) for threads in (1, 2)]
        pbest = min(range(2), key=lambda k: runs[k].seconds)
        r = runs[pbest]
        print(f"\n{name}: {len(p.cameras)} cameras, {len(p.points)} points, {p.n_obs} observations, "
              f"initial cost {c0:.6g}")
        print(f"  photokit LM+Schur : {r.seconds:8.2f} s ({pbest + 1} thread(s); {runs[1 - pbest].seconds:.2f} s with "
              f"{2 - pbest}), final cost {r.final_cost:.8g}, {r.iterations} iterations, "
              f"{'converged' if r.converged else 'NOT converged'} ({getattr(r, 'termination', '-')}); Ceres's rule")
        col = [pycolmap_ba(p, threads) for threads in (1, 2)]
        if col[0] is None:
            print("  pycolmap / Ceres  : not installed (pip install '.[bench]')")
        else:
            best = min(range(2), key=lambda k: col[k][0])
            tc, cc, behind, its = col[best]
            print(f"  pycolmap / Ceres  : {tc:8.2f} s ({best + 1} thread(s); {col[1 - best][0]:.2f} s with "
                  f"{2 - best}), final cost {cc:.8g} re-scored with photokit's residual, {its} iterations; "
                  f"{behind} point(s) behind a camera")
            if not cc < c0:
                print("  -> pycolmap's solution is not a solution of the BAL problem: COLMAP zeroes the residual of a "
                      "point behind a camera, and those points drift; no time ratio is meaningful here")
            else:
                print(f"  -> ratio photokit / Ceres at the same stopping rule: time {r.seconds / tc:.2f}, final cost "
                      f"{r.final_cost / cc:.6f}")
        if args.quick:
            continue
        full = solve(p, max_iter=300, ftol=1e-12)
        ts, cs, nf = scipy_cookbook(p)
        reach = time_to_reach(full, cs)
        print(f"  scipy cookbook    : {ts:8.2f} s, final cost {cs:.8g}, {nf} function evaluations")
        print(f"  photokit reaches scipy's final cost in {reach:.2f} s -> {ts / reach:.1f}x faster"
              if np.isfinite(reach) else "  photokit did not reach scipy's final cost")
        print(f"  photokit to ftol 1e-12: {full.seconds:.2f} s, final cost {full.final_cost:.10g}, "
              f"{full.iterations} iterations ({getattr(full, 'termination', '-')})")


if __name__ == "__main__":
    main()
