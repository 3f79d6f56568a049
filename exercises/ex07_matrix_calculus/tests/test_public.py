"""Public tests of exercise 7 (shipped with the notebook; check("qN") runs them)."""

import numpy as np
import pytest

from photokit.grading import expect_array, expect_close
from photokit.rotation import euler_to_matrix

RNG = np.random.default_rng(71)


@pytest.mark.question("q1")
@pytest.mark.points(1)
def test_vec_column_major(sub):
    A = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    expect_close(expect_array(sub.vec(A), shape=(6,), name="vec(A)"), [1, 4, 2, 5, 3, 6], name="vec(A)")


@pytest.mark.question("q1")
@pytest.mark.points(1)
def test_vec_matrix(sub):
    A, X, B = RNG.normal(size=(2, 3)), RNG.normal(size=(3, 4)), RNG.normal(size=(4, 5))
    K = expect_array(sub.vec_matrix(A, B), shape=(10, 12), name="vec_matrix(A, B)")
    expect_close(K @ X.ravel(order="F"), (A @ X @ B).ravel(order="F"), name="vec_matrix(A, B) @ vec X")


@pytest.mark.question("q2")
@pytest.mark.points(0.5)
def test_commutation_small(sub):
    X = np.arange(6.0).reshape(2, 3)
    K = expect_array(sub.commutation(2, 3), shape=(6, 6), name="commutation(2, 3)")
    expect_close(K @ X.ravel(order="F"), X.T.ravel(order="F"), name="K vec X")


@pytest.mark.question("q3")
@pytest.mark.points(2)
def test_euler_DR_finite_differences(sub):
    a = RNG.normal(size=3)
    J = expect_array(sub.euler_DR(*a), shape=(9, 3), name="euler_DR")
    h = 1e-6
    fd = np.column_stack([(euler_to_matrix(*(a + h * e)) - euler_to_matrix(*(a - h * e))).ravel(order="F") / (2 * h)
                          for e in np.eye(3)])
    expect_close(J, fd, rtol=1e-6, atol=1e-9, name="euler_DR against central differences")


@pytest.mark.question("q4")
@pytest.mark.points(0.5)
def test_Dfp_simple(sub):
    expect_close(expect_array(sub.Dfp([2.0, 4.0, 2.0]), shape=(2, 3), name="Dfp"),
                 [[0.5, 0.0, -0.5], [0.0, 0.5, -1.0]], name="Dfp([2, 4, 2])")


@pytest.mark.question("q5")
@pytest.mark.points(1)
def test_J_E_finite_differences(sub):
    X = RNG.normal(size=3)
    g_nu = np.r_[0.1 * RNG.normal(size=3), RNG.normal(size=2), 10.0]
    g_tau = np.r_[0.4 * RNG.normal(size=3), 0.2 * RNG.normal(size=3)]

    def proj(X):
        P = euler_to_matrix(*g_tau[:3]) @ (euler_to_matrix(*g_nu[:3]) @ X + g_nu[3:]) + g_tau[3:]
        return P[:2] / P[2]

    J = expect_array(sub.J_E(X, g_nu, g_tau), shape=(2, 3), name="J_E")
    h = 1e-6
    fd = np.column_stack([(proj(X + h * e) - proj(X - h * e)) / (2 * h) for e in np.eye(3)])
    expect_close(J, fd, rtol=1e-6, atol=1e-9, name="J_E against central differences")
