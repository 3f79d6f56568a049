"""Public tests of exercise 5 (shipped with the notebook; check("qN") runs them)."""

import numpy as np
import pytest

from photokit import collinearity as col
from photokit.grading import expect_array, expect_close
from photokit.rotation import euler_to_matrix, opk_to_matrix, skew

R = euler_to_matrix(0.05, -0.1, 0.02)
T = np.array([1.0, 0.1, 0.05])
RNG = np.random.default_rng(6)
X = RNG.uniform(-2, 2, (10, 3)) + [0, 0, 8]
X1 = X[:, :2] / X[:, 2:]
X2 = (X @ R.T + T)[:, :2] / (X @ R.T + T)[:, 2:]


@pytest.mark.question("q1")
@pytest.mark.points(2)
def test_essential_from_pose(sub):
    E = expect_array(sub.essential_from_pose(R, T), shape=(3, 3), finite=True, name="essential_from_pose(R, t)")
    expect_close(E, skew(T) @ R, name="essential_from_pose(R, t)")


@pytest.mark.question("q2")
@pytest.mark.points(2)
def test_epipolar_residuals_vanish_for_true_points(sub):
    r = expect_array(sub.epipolar_residuals(skew(T) @ R, X1, X2), shape=(10,), finite=True, name="epipolar_residuals")
    expect_close(r, np.zeros(10), atol=1e-12, name="epipolar_residuals")


@pytest.mark.question("q3")
@pytest.mark.points(3)
def test_triangulate_two(sub):
    P1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = np.hstack([R, T[:, None]])
    got = expect_array(sub.triangulate_two(P1, P2, X1, X2), shape=(10, 3), finite=True, name="triangulate_two")
    expect_close(got, X, atol=1e-9, name="triangulate_two")


@pytest.mark.question("q4")
@pytest.mark.points(2)
def test_parallax_point(sub):
    c, b = 152.0, 90.0
    Xm = np.array([40.0, -30.0, -5.0])
    xl = col.project(Xm, np.eye(3), [0, 0, c], c)
    xr = col.project(Xm, np.eye(3), [b, 0, c], c)
    got = expect_array(sub.parallax_point(xl[0], xl[1], xr[0], c, b), shape=(3,), name="parallax_point")
    expect_close(got, Xm, atol=1e-9, name="parallax_point")


@pytest.mark.question("q5")
@pytest.mark.points(2)
def test_helmert_apply(sub):
    x = RNG.normal(size=(4, 3))
    got = expect_array(sub.helmert_apply(2.0, 0.1, -0.2, 0.3, [1.0, 2.0, 3.0], x), shape=(4, 3), name="helmert_apply")
    expect_close(got, 2.0 * x @ opk_to_matrix(0.1, -0.2, 0.3) + [1.0, 2.0, 3.0], name="helmert_apply")
