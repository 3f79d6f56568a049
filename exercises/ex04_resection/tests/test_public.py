"""Public tests of exercise 4 (shipped with the notebook; check("qN") runs them)."""

import numpy as np
import pytest

from photokit import camera as cam
from photokit import collinearity as col
from photokit import resection as rs
from photokit.errors import BehindCameraError
from photokit.grading import GradingFailure, expect_array, expect_close
from photokit.rotation import euler_to_matrix, opk_to_matrix

K = cam.calibration_matrix(2.0, 0.1, -0.1)
R = euler_to_matrix(0.3, -0.2, 0.5)
C = np.array([0.5, -0.5, -4.0])
P_TRUE = col.projection_matrix(K, R, C)
RNG = np.random.default_rng(4)
X_OBJ = RNG.uniform(-1, 1, (8, 3))
X_IMG = col.project_homogeneous(P_TRUE, X_OBJ)


def _same_up_to_scale(P, Q):
    P = np.asarray(P, float) / np.linalg.norm(P)
    Q = Q / np.linalg.norm(Q)
    return min(np.abs(P - Q).max(), np.abs(P + Q).max())


@pytest.mark.question("q1")
@pytest.mark.points(2)
def test_dlt_rows(sub):
    r = expect_array(sub.dlt_rows(2.0, 3.0, 1.0, -1.0, 5.0), shape=(2, 12), finite=True, name="dlt_rows(...)")
    expect_close(r, [[0, 0, 0, 0, -1, 1, -5, -1, 3, -3, 15, 3], [1, -1, 5, 1, 0, 0, 0, 0, -2, 2, -10, -2]],
                 name="dlt_rows(2, 3, 1, -1, 5)")


@pytest.mark.question("q2")
@pytest.mark.points(3)
def test_dlt_solve_exact(sub):
    P = expect_array(sub.dlt_solve(X_IMG, X_OBJ), shape=(3, 4), finite=True, name="dlt_solve(x, X)")
    assert _same_up_to_scale(P, P_TRUE) < 1e-8, "dlt_solve(x, X) is not the true P up to scale"


@pytest.mark.question("q3")
@pytest.mark.points(2)
def test_camera_centre(sub):
    expect_close(expect_array(sub.camera_centre(P_TRUE), shape=(3,), name="camera_centre(P)"), C, atol=1e-10,
                 name="camera_centre(P)")


@pytest.mark.question("q4")
@pytest.mark.points(2)
def test_ray_cosines(sub):
    x = np.array([[10.0, 0.0], [0.0, 10.0], [-10.0, -10.0]])
    got = expect_array(sub.ray_cosines(x, 50.0), shape=(3,), finite=True, name="ray_cosines(x, 50)")
    j = rs.rays(x, 50.0)
    expect_close(got, [j[1] @ j[2], j[0] @ j[2], j[0] @ j[1]], name="ray_cosines(x, 50)")


@pytest.mark.question("q5")
@pytest.mark.points(3)
def test_gauss_newton_step_converges(sub):
    M = opk_to_matrix(0.02, -0.01, 0.4)
    X0 = np.array([100.0, 50.0, 800.0])
    X = np.column_stack([RNG.uniform(-300, 300, 8), RNG.uniform(-300, 300, 8), RNG.uniform(0, 50, 8)])
    x = col.project(X, M, X0, 100.0)
    q = np.array([0.0, 0.0, 0.3, 80.0, 70.0, 780.0])
    # the first step, with hints for the classic mistakes
    ell = (x - col.project(X, opk_to_matrix(*q[:3]), q[3:], 100.0, allow_behind=True)).ravel()
    A = col.project_jacobians(X, q[:3], q[3:], 100.0, allow_behind=True).d_eo.reshape(-1, 6)
    dq = np.linalg.solve(A.T @ A, A.T @ ell)
    first = expect_array(sub.gauss_newton_step(x, X, 100.0, q), shape=(6,), finite=True, name="gauss_newton_step")
    expect_close(first, q + dq, rtol=1e-6, atol=1e-8, name="the first step from q0", hints=[
        (q - dq, "the step has the wrong sign: the misclosure is observed minus computed, l = x_obs - x(q), "
                 "and the new vector is q + dq"),
        (dq, "return the new vector q + dq, not the increment dq"),
    ])
    q = first
    try:
        for _ in range(7):
            q = expect_array(sub.gauss_newton_step(x, X, 100.0, q), shape=(6,), finite=True, name="gauss_newton_step")
    except BehindCameraError:
        raise GradingFailure("the iteration diverged until the camera was behind the points: check the sign of the "
                             "misclosure l = x_obs - x(q) and that the step is added", kind="value") from None
    expect_close(q, [0.02, -0.01, 0.4, 100.0, 50.0, 800.0], atol=1e-6, name="q after 8 steps")


@pytest.mark.question("q6")
@pytest.mark.points(1)
def test_resection_sigma0(sub):
    v = np.array([[0.001, -0.002], [0.003, 0.0], [-0.001, 0.002], [0.0, -0.001], [0.002, 0.001]])
    expect_close(sub.resection_sigma0(v), np.sqrt((v**2).sum() / 4), name="resection_sigma0(v)")
