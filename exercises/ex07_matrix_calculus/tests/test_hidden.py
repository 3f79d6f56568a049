"""Hidden tests of exercise 7 (never shipped)."""

import numpy as np
import pytest

from photokit.grading import expect_close
from photokit.rig import cro_blocks
from photokit.rotation import euler_jacobian


@pytest.mark.question("q1")
@pytest.mark.points(0.5)
def test_vec_matrix_square_hidden(sub):
    rng = np.random.default_rng(17)
    A, B = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    expect_close(np.asarray(sub.vec_matrix(A, B)), np.kron(B.T, A), name="vec_matrix of square matrices")


@pytest.mark.question("q2")
@pytest.mark.points(0.5)
def test_commutation_properties_hidden(sub):
    K = np.asarray(sub.commutation(3, 4), float)
    rng = np.random.default_rng(27)
    X = rng.normal(size=(3, 4))
    expect_close(K @ X.ravel(order="F"), X.T.ravel(order="F"), name="K_34 vec X")
    expect_close(np.asarray(sub.commutation(4, 3), float) @ K, np.eye(12), name="K_43 K_34")


@pytest.mark.question("q3")
@pytest.mark.points(1)
def test_euler_DR_against_photokit_hidden(sub):
    rng = np.random.default_rng(37)
    for _ in range(5):
        a = rng.uniform(-np.pi, np.pi, 3)
        expect_close(np.asarray(sub.euler_DR(*a)), euler_jacobian(*a), rtol=1e-10, atol=1e-12, name="euler_DR")


@pytest.mark.question("q4")
@pytest.mark.points(0.5)
def test_Dfp_random_hidden(sub):
    rng = np.random.default_rng(47)
    W = rng.normal(size=3) + [0, 0, 5]
    x, y, z = W
    expect_close(np.asarray(sub.Dfp(W)), [[1 / z, 0, -x / z**2], [0, 1 / z, -y / z**2]], name="Dfp(W)")


@pytest.mark.question("q5")
@pytest.mark.points(1)
def test_J_E_against_photokit_hidden(sub):
    rng = np.random.default_rng(57)
    for _ in range(5):
        X = rng.normal(size=3) * 20
        g_nu = np.r_[0.2 * rng.normal(size=3), rng.normal(size=2), 1000.0]
        g_tau = np.r_[np.deg2rad(30) * rng.normal(size=3), 0.2 * rng.normal(size=3)]
        ref = cro_blocks(X[None], g_nu[None], g_tau[None])["J_E"][0]
        expect_close(np.asarray(sub.J_E(X, g_nu, g_tau)), ref, rtol=1e-9, atol=1e-14, name="J_E")
