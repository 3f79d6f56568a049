"""Public tests of exercise 3 (shipped with the notebook; check("qN") runs them)."""

import numpy as np
import pytest

from photokit import lsq
from photokit.grading import expect_array, expect_close, expect_equal

T = np.arange(6.0)
A = np.column_stack([np.ones(6), T])
Y = np.array([1.02, 1.49, 2.03, 2.48, 3.01, 3.52])
P = np.array([1.0, 2.0, 1.0, 2.0, 1.0, 2.0])


@pytest.mark.question("q1")
@pytest.mark.points(2)
def test_normal_equations(sub):
    out = sub.normal_equations(A, Y, P)
    assert isinstance(out, tuple) and len(out) == 2, "normal_equations should return the tuple (N, n)"
    N, n = out
    expect_close(expect_array(N, shape=(2, 2), name="N"), A.T @ np.diag(P) @ A, name="N")
    expect_close(expect_array(n, shape=(2,), name="n"), A.T @ np.diag(P) @ Y, name="n")


@pytest.mark.question("q2")
@pytest.mark.points(2)
def test_sigma0_and_redundancy(sub):
    res = lsq.adjust_linear(A, Y, P)
    s0, r = sub.sigma0_and_redundancy(A, Y, P, res.x)
    expect_equal(r, 4, name="r")
    expect_close(s0, res.sigma0, name="sigma0")


@pytest.mark.question("q3")
@pytest.mark.points(2)
def test_radius_step_from_4(sub):
    areas = np.array([78.54, 78.50, 78.58])
    R1 = sub.radius_step(areas, 4.0)
    y = areas - np.pi * 16.0
    dR = y.mean() / (8 * np.pi)
    expect_close(R1, 4.0 + dR, name="radius_step(areas, 4.0)",
                 hints=[(4.0 - dR, "the correction has the wrong sign: the misclosure is observed minus computed, "
                                   "y = A_obs - pi R0^2"),
                        (dR, "return the improved radius R0 + dR, not the correction dR")])


@pytest.mark.question("q4")
@pytest.mark.points(2)
def test_normalized_residuals(sub):
    w = expect_array(sub.normalized_residuals(A, Y, P, 0.02), shape=(6,), finite=True, name="normalized_residuals")
    expect_close(w, lsq.data_snooping(lsq.adjust_linear(A, Y, P, sigma0_prior=0.02)).w, name="normalized_residuals")


@pytest.mark.question("q5")
@pytest.mark.points(1)
def test_no_blunder_in_good_data(sub):
    expect_equal(sub.find_blunder(A, Y, P, 0.02), None, name="find_blunder(...)")
