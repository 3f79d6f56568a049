"""Hidden tests of exercise 4 (never shipped)."""

import numpy as np
import pytest

from photokit import collinearity as col
from photokit import resection as rs
from photokit.datasets import resection_sample
from photokit.errors import BehindCameraError
from photokit.grading import GradingFailure, expect_close
from photokit.rotation import opk_to_matrix


@pytest.mark.question("q1")
@pytest.mark.points(1)
def test_dlt_rows_annihilate_the_true_P_hidden(sub):
    P = col.photogrammetric_projection_matrix(opk_to_matrix(0.1, 0.2, 0.3), [1.0, 2.0, 30.0], 10.0)
    Xp = np.array([3.0, -2.0, 1.5])
    x, y = col.project_homogeneous(P, Xp[None])[0]
    expect_close(np.asarray(sub.dlt_rows(x, y, *Xp)) @ P.ravel(), [0.0, 0.0], atol=1e-10, name="rows @ vec(P)")


@pytest.mark.question("q2")
@pytest.mark.points(2)
def test_dlt_solve_photogrammetric_hidden(sub):
    rng = np.random.default_rng(12)
    M = opk_to_matrix(-0.05, 0.04, 2.0)
    X = np.column_stack([rng.uniform(-2, 2, 10), rng.uniform(-2, 2, 10), rng.uniform(-1, 1, 10)])
    X0 = np.array([0.3, -0.2, 9.0])
    x = col.project(X, M, X0, 1.5)
    io, M2, X02 = col.decompose_photogrammetric(np.asarray(sub.dlt_solve(x, X), float))
    expect_close(M2, M, atol=1e-7, name="M from your DLT")
    expect_close(X02, X0, atol=1e-6, name="X0 from your DLT")


@pytest.mark.question("q3")
@pytest.mark.points(1)
def test_camera_centre_scaled_hidden(sub):
    P = -7.5 * col.photogrammetric_projection_matrix(opk_to_matrix(0.3, -0.1, 1.0), [10.0, 20.0, 500.0], 35.0)
    expect_close(sub.camera_centre(P), [10.0, 20.0, 500.0], atol=1e-8, name="camera_centre(-7.5 P)")


@pytest.mark.question("q4")
@pytest.mark.points(1)
def test_ray_cosines_dewitt_hidden(sub):
    s = resection_sample("dewitt_resect_sample")
    j = rs.rays(s["x"][:3], s["c"])
    expect_close(sub.ray_cosines(s["x"][:3], s["c"]), [j[1] @ j[2], j[0] @ j[2], j[0] @ j[1]],
                 name="ray_cosines on the DeWitt points")


@pytest.mark.question("q5")
@pytest.mark.points(2)
def test_gauss_newton_dewitt_hidden(sub):
    s = resection_sample("mikhail_resection_jeffwalton")
    ini = s["raw"]["input"]["initial_eo"]
    q = np.array([ini[k] for k in ("omega", "phi", "kappa", "XL", "YL", "ZL")], float)
    try:
        for _ in range(10):
            q = np.asarray(sub.gauss_newton_step(s["x"], s["X"], s["c"], q), float)
    except BehindCameraError:
        raise GradingFailure("the iteration diverged until the camera was behind the points: check the sign of the "
                             "misclosure l = x_obs - x(q) and that the step is added", kind="value") from None
    r = rs.resect(s["x"], s["X"], s["c"])
    expect_close(q[3:], r.X0, atol=1e-4, name="(X0, Y0, Z0) after 10 steps")


@pytest.mark.question("q6")
@pytest.mark.points(1)
def test_resection_sigma0_matches_photokit_hidden(sub):
    s = resection_sample("dewitt_resect_sample")
    r = rs.resect(s["x"], s["X"], s["c"])
    expect_close(sub.resection_sigma0(r.residuals), r.sigma0, name="resection_sigma0 on DeWitt's sample")
