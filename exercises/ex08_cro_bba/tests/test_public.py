"""Public tests of exercise 8 (shipped with the notebook; check("qN") runs them)."""

import numpy as np
import pytest

from photokit.grading import expect_array, expect_close, expect_equal
from photokit.rotation import euler_to_matrix

RNG = np.random.default_rng(81)


def _poses(rng):
    X = rng.normal(size=3)
    g_nu = np.r_[0.1 * rng.normal(size=3), rng.normal(size=2), 10.0]
    g_tau = np.r_[0.4 * rng.normal(size=3), 0.2 * rng.normal(size=3)]
    return X, g_nu, g_tau


def _proj(X, g_nu, g_tau):
    P = euler_to_matrix(*g_tau[:3]) @ (euler_to_matrix(*g_nu[:3]) @ X + g_nu[3:]) + g_tau[3:]
    return P[:2] / P[2]


@pytest.mark.question("q1")
@pytest.mark.points(1)
def test_compose_pose(sub):
    Rn, Rt = euler_to_matrix(0.1, 0.2, -0.3), euler_to_matrix(0.5, 0.0, 0.0)
    tn, tt = np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.1, 0.0])
    out = sub.compose_pose(Rt, tt, Rn, tn)
    assert isinstance(out, tuple) and len(out) == 2, "compose_pose returns the tuple (R_mu, t_mu)"
    X = np.array([3.0, -1.0, 2.0])
    R, t = out
    expect_close(expect_array(R, shape=(3, 3), name="R_mu") @ X + np.asarray(t), Rt @ (Rn @ X + tn) + tt,
                 name="G_mu X")


@pytest.mark.question("q2")
@pytest.mark.points(1)
def test_unknowns_small(sub):
    expect_equal(tuple(sub.unknowns(2, 3, 10)), (66, 54), name="unknowns(2, 3, 10)")


@pytest.mark.question("q3")
@pytest.mark.points(2)
def test_J_D_finite_differences(sub):
    X, g_nu, g_tau = _poses(RNG)
    J = expect_array(sub.J_D(X, g_nu, g_tau), shape=(2, 6), name="J_D")
    h = 1e-6
    fd = np.column_stack([(_proj(X, g_nu, g_tau + h * e) - _proj(X, g_nu, g_tau - h * e)) / (2 * h)
                          for e in np.eye(6)])
    expect_close(J, fd, rtol=1e-5, atol=1e-8, name="J_D against central differences")


@pytest.mark.question("q4")
@pytest.mark.points(1)
def test_rrv_simple(sub):
    expect_close(sub.rrv(np.array([1.0, -1.0, 1.0, -1.0]), 2), np.sqrt(2.0), name="rrv([1, -1, 1, -1], 2)")


@pytest.mark.question("q5")
@pytest.mark.points(1)
def test_expected_rms(sub):
    expect_close(sub.expected_rms(2.0, 100, 19), 1.8, name="expected_rms(2, 100, 19)")


@pytest.mark.question("q5")
@pytest.mark.points(1)
def test_rms_ratio_small_block(sub):
    """fewer unknowns leave the larger expected RMS"""
    r = sub.rms_ratio(100, 19, 10)
    expect_close(r, np.sqrt(90 / 81), rtol=1e-9, name="rms_ratio(100, 19, 10)",
                 hints=[(1 / np.sqrt(90 / 81), "the ratio is upside down: CRO-BBA's RMS over BBA's"),
                        (90 / 81, "that is the ratio of the variances; the RMS is its square root")])
