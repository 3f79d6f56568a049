"""Hidden tests of exercise 3 (never shipped)."""

import numpy as np
import pytest

from photokit import lsq
from photokit.grading import expect_close, expect_equal

rng = np.random.default_rng(31)
A3 = np.column_stack([np.ones(25), rng.uniform(0, 10, 25), rng.uniform(-5, 5, 25)])
Y3 = A3 @ [0.4, -1.3, 2.2] + 0.05 * rng.normal(size=25)
P3 = rng.uniform(0.5, 3.0, 25)


@pytest.mark.question("q1")
@pytest.mark.points(1)
def test_normal_equations_three_unknowns_hidden(sub):
    N, n = sub.normal_equations(A3, Y3, P3)
    expect_close(N, A3.T @ (P3[:, None] * A3), name="N")
    expect_close(n, A3.T @ (P3 * Y3), name="n")


@pytest.mark.question("q2")
@pytest.mark.points(1)
def test_sigma0_weighted_hidden(sub):
    res = lsq.adjust_linear(A3, Y3, P3)
    s0, r = sub.sigma0_and_redundancy(A3, Y3, P3, res.x)
    expect_equal(r, 22, name="r")
    expect_close(s0, res.sigma0, name="sigma0")


@pytest.mark.question("q3")
@pytest.mark.points(1)
def test_radius_iterations_converge_hidden(sub):
    areas = np.array([12.0, 12.6, 12.3, 12.1])
    R = 1.0
    for _ in range(30):
        R = sub.radius_step(areas, R)
    expect_close(R, np.sqrt(areas.mean() / np.pi), name="R after iterating radius_step")


@pytest.mark.question("q4")
@pytest.mark.points(1)
def test_normalized_residuals_three_unknowns_hidden(sub):
    res = lsq.adjust_linear(A3, Y3, P3, sigma0_prior=0.05)
    expect_close(sub.normalized_residuals(A3, Y3, P3, 0.05), lsq.data_snooping(res).w, rtol=1e-6,
                 name="normalized_residuals")


@pytest.mark.question("q5")
@pytest.mark.points(2)
def test_planted_blunder_found_hidden(sub):
    y = Y3.copy()
    y[17] += 0.6
    expect_equal(sub.find_blunder(A3, y, P3, 0.05), 17, name="find_blunder with a blunder in observation 17")
