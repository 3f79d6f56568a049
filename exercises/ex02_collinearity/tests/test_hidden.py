"""Hidden tests of exercise 2 (never shipped)."""

import numpy as np
import pytest

from photokit import camera as cam
from photokit import collinearity as col
from photokit.grading import expect_array, expect_close
from photokit.rotation import opk_to_matrix

rng = np.random.default_rng(97)
M2 = opk_to_matrix(-0.3, 0.25, -2.4)
X02 = np.array([-120.0, 3400.0, 900.0])
X2 = np.column_stack([rng.uniform(-600, 400, 40), rng.uniform(3000, 3800, 40), rng.uniform(-30, 60, 40)])


@pytest.mark.question("q1")
@pytest.mark.points(2)
def test_many_points_strong_tilt_hidden(sub):
    xy = expect_array(sub.collinearity(X2, M2, X02, 35.0, 0.2, -0.1), shape=(40, 2), finite=True,
                      name="collinearity(...)")
    expect_close(xy, col.project(X2, M2, X02, 35.0, 0.2, -0.1), name="collinearity(...)")


@pytest.mark.question("q2")
@pytest.mark.points(1)
def test_brown_offset_principal_point_hidden(sub):
    xy = np.array([[1.5, -2.0], [0.3, 0.4]])
    got = sub.brown_offset(xy, 1.5, -2.0, 1e-3, 0.0, 0.0, 0.0, 0.0)
    expect_close(expect_array(got, shape=(2, 2), name="brown_offset(...)")[0], [0.0, 0.0], atol=1e-15,
                 name="offset at the principal point")
    expect_close(got, cam.distortion_offset(xy - [1.5, -2.0], cam.Distortion(k1=1e-3)), name="brown_offset(...)")


@pytest.mark.question("q3")
@pytest.mark.points(1)
def test_correct_is_not_forward_model_hidden(sub):
    coef = dict(k1=2e-4, k2=-1e-7, k3=0.0, p1=2e-5, p2=-1e-5)
    io = cam.InteriorOrientation(c=35.0, distortion=cam.Distortion(**coef, model="correction"))
    ideal = np.array([[15.0, 10.0], [-12.0, 8.0]])
    measured = cam.distort(ideal, io)
    expect_close(sub.correct(measured, 0.0, 0.0, **coef), ideal, atol=1e-9, name="correct(...)")


@pytest.mark.question("q4")
@pytest.mark.points(1)
def test_projection_matrix_value_hidden(sub):
    P = sub.projection_matrix(M2, X02, 35.0, 0.2, -0.1)
    ref = col.photogrammetric_projection_matrix(M2, X02, 35.0, 0.2, -0.1)
    P = expect_array(P, shape=(3, 4), finite=True, name="projection_matrix(...)")
    # P is homogeneous: compare after fixing the scale
    expect_close(P / P[2, 3], ref / ref[2, 3], name="projection_matrix(...) up to scale")


@pytest.mark.question("q5")
@pytest.mark.points(2)
def test_decompose_scaled_and_negated_hidden(sub):
    P = -4.2 * col.photogrammetric_projection_matrix(M2, X02, 35.0, 0.2, -0.1)
    c, xp, yp, X0 = sub.decompose(P)
    expect_close(np.array([c, xp, yp]), [35.0, 0.2, -0.1], atol=1e-9, name="(c, xp, yp)")
    expect_close(np.asarray(X0), X02, atol=1e-6, name="X0")


@pytest.mark.question("q6")
@pytest.mark.points(1)
def test_d_xy_d_X0_strong_tilt_hidden(sub):
    J = expect_array(sub.d_xy_d_X0(X2, M2, X02, 35.0), shape=(40, 2, 3), finite=True, name="d_xy_d_X0(...)")
    expect_close(J, col.project_jacobians(X2, (-0.3, 0.25, -2.4), X02, 35.0).d_eo[:, :, 3:], rtol=1e-8, atol=1e-12,
                 name="d_xy_d_X0(...)")
