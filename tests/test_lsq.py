"""photokit.lsq: NIST StRD certified by exact rational arithmetic, statistics, IRLS, GN/LM, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from photokit import lsq
from photokit.datasets import load_json
from photokit.errors import (
    ConvergenceError,
    DegenerateConfigurationError,
    NonFiniteError,
    ShapeError,
    TooFewPointsError,
)


def _nist():
    return load_json("nist_strd_lls_norris_longley")


def _exact(rows, y):
    """Exact least squares in rational arithmetic (how NIST certifies): estimates, standard errors,
    residual standard deviation, as floats from 30-digit values."""
    import sympy as sp

    A = sp.Matrix([[sp.Rational(str(v)) for v in r] for r in rows])
    b = sp.Matrix([sp.Rational(str(v)) for v in y])
    N = A.T * A
    x = N.LUsolve(A.T * b)
    e = b - A * x
    dof = A.rows - A.cols
    s2 = (e.T * e)[0] / dof
    Ninv = N.inv()
    se = [sp.sqrt(s2 * Ninv[i, i]).evalf(30) for i in range(A.cols)]
    return (np.array([float(v) for v in x]), np.array([float(v) for v in se]), float(sp.sqrt(s2).evalf(30)))


def test_nist_norris():
    d = _nist()["norris"]
    x = np.array(d["data_x"])
    rows = [[1, v] for v in d["data_x"]]
    xe, see, sde = _exact(rows, d["data_y"])
    res = lsq.adjust_linear(np.column_stack([np.ones_like(x), x]), np.array(d["data_y"]))
    # log relative errors above 11 (the intercept is small next to x up to 1000)
    np.testing.assert_allclose(res.x, xe, rtol=1e-11)
    np.testing.assert_allclose(res.std, see, rtol=1e-12)
    assert res.sigma0 == pytest.approx(sde, rel=1e-13)
    assert res.redundancy == 34


def test_nist_longley_badly_conditioned():
    d = _nist()["longley"]["data"]
    X = np.column_stack([d[f"x{i}"] for i in range(1, 7)])
    A = np.column_stack([np.ones(len(d["y"])), X])
    xe, see, sde = _exact(A.tolist(), d["y"])
    res = lsq.adjust_linear(A, np.array(d["y"], float))
    # about 11 correct digits on a problem whose normal matrix has condition ~1e9 (QR, not A'A)
    np.testing.assert_allclose(res.x, xe, rtol=1e-10)
    np.testing.assert_allclose(res.std, see, rtol=1e-11)
    assert res.sigma0 == pytest.approx(sde, rel=1e-12)
    naive = np.linalg.solve(A.T @ A, A.T @ np.array(d["y"], float))
    assert np.max(np.abs(res.x - xe) / np.abs(xe)) < 1e-2 * np.max(np.abs(naive - xe) / np.abs(xe))


# ----------------------------------------------------------------------------- statistics
def _line(rng, n=30, sigma=0.01):
    t = np.linspace(0, 10, n)
    A = np.column_stack([np.ones(n), t])
    y = 2.0 + 0.5 * t + sigma * rng.normal(size=n)
    return A, y


def test_redundancy_numbers_and_qvv(rng):
    A, y = _line(rng)
    p = rng.uniform(0.5, 2.0, len(y))
    res = lsq.adjust_linear(A, y, p)
    assert res.redundancy_numbers.sum() == pytest.approx(res.redundancy)
    assert np.all((0 <= res.redundancy_numbers) & (res.redundancy_numbers <= 1))
    Qvv = np.diag(1 / p) - A @ res.Qxx @ A.T
    np.testing.assert_allclose(res.qvv_diag, np.diag(Qvv), atol=1e-14)
    np.testing.assert_allclose(res.redundancy_numbers, np.diag(Qvv @ np.diag(p)), atol=1e-14)
    np.testing.assert_allclose(np.diag(res.Qvv_P), res.redundancy_numbers, atol=1e-14)
    # residuals are orthogonal to the columns of A in the P-metric
    np.testing.assert_allclose(A.T @ (p * res.residuals), 0, atol=1e-12)


def test_full_weight_matrix_matches_whitening(rng):
    A, y = _line(rng, 12)
    B = rng.normal(size=(12, 12))
    C = B @ B.T + 12 * np.eye(12)  # a covariance
    P = np.linalg.inv(C)
    res = lsq.adjust_linear(A, y, P)
    L = np.linalg.cholesky(C)
    Aw, yw = np.linalg.solve(L, A), np.linalg.solve(L, y)
    np.testing.assert_allclose(res.x, np.linalg.lstsq(Aw, yw, rcond=None)[0], rtol=1e-12)
    Qvv = C - A @ res.Qxx @ A.T
    np.testing.assert_allclose(res.redundancy_numbers, np.diag(Qvv @ P), atol=1e-12)
    np.testing.assert_allclose(res.qvv_diag, np.diag(Qvv), atol=1e-12)
    # a diagonal P given as a full matrix gives the same w-test as the vector form
    p = rng.uniform(0.5, 2.0, 12)
    s1 = lsq.data_snooping(lsq.adjust_linear(A, y, p))
    s2 = lsq.data_snooping(lsq.adjust_linear(A, y, np.diag(p)))
    np.testing.assert_allclose(s1.w, s2.w, rtol=1e-10)
    np.testing.assert_allclose(s1.mdb, s2.mdb, rtol=1e-10)
    # the quantiles are the normal ones (statistics.NormalDist); a level that is no probability is refused
    from scipy.stats import norm

    s3 = lsq.data_snooping(lsq.adjust_linear(A, y, p), alpha=1e-12, beta=0.05)
    assert s3.critical == pytest.approx(norm.isf(0.5e-12), rel=1e-12)
    assert s3.delta0 == pytest.approx(norm.isf(0.5e-12) + norm.isf(0.05), rel=1e-12)
    for bad in ({"alpha": 0}, {"alpha": 1.0}, {"alpha": float("nan")}, {"beta": 0}, {"beta": -0.2}):
        with pytest.raises(ShapeError, match="strictly between 0 and 1"):
            lsq.data_snooping(lsq.adjust_linear(A, y, p), **bad)


def test_global_test(rng):
    A, y = _line(rng, 200, sigma=0.01)
    ok = lsq.global_test(lsq.adjust_linear(A, y, sigma0_prior=0.01))
    assert ok.passed and ok.dof == 198
    bad = lsq.global_test(lsq.adjust_linear(A, y, sigma0_prior=0.001))  # weights claim 10x better data
    assert not bad.passed and bad.p_value < 1e-10
    assert "REJECTED" in str(bad)


def test_data_snooping_finds_a_planted_blunder(rng):
    A, y = _line(rng, 30, sigma=0.01)
    y[7] += 0.12
    res = lsq.adjust_linear(A, y, sigma0_prior=0.01)
    s = lsq.data_snooping(res)
    assert s.suspects[0] == 7 and abs(s.w[7]) > s.critical
    assert s.critical == pytest.approx(3.2905, abs=1e-4) and s.delta0 == pytest.approx(4.1321, abs=1e-4)
    final, rejected = lsq.snoop(A, y, sigma0_prior=0.01)
    assert rejected == [7] and final.n == 29
    assert lsq.global_test(final).passed


def test_mdb_and_external_reliability(rng):
    A, y = _line(rng, 15, sigma=0.01)
    p = np.full(15, 1.0 / 0.01**2)
    res = lsq.adjust_linear(A, y, p)
    s = lsq.data_snooping(res)
    r = res.redundancy_numbers
    np.testing.assert_allclose(s.mdb, s.delta0 * 0.01 / np.sqrt(r), rtol=1e-12)
    np.testing.assert_allclose(s.bar_delta0, s.delta0 * np.sqrt((1 - r) / r), rtol=1e-12)
    # the effect of a bias of size MDB_i in observation i on the estimate, by re-adjusting
    i = 3
    yb = y.copy()
    yb[i] += s.mdb[i]
    np.testing.assert_allclose(lsq.adjust_linear(A, yb, p).x - res.x, s.external[i], rtol=1e-9, atol=1e-14)


def test_huber_irls_recovers_a_line_with_outliers(rng):
    A, y = _line(rng, 40, sigma=0.02)
    out = [3, 11, 25, 31, 38]
    y[out] += np.array([0.8, 1.2, 0.5, 2.0, 1.6])  # one-sided: they pull a plain fit away
    ols = lsq.adjust_linear(A, y)
    rob = lsq.adjust_robust(A, y, loss="huber", k=1.5, sigma0_prior=0.02)
    truth = np.array([2.0, 0.5])
    assert np.abs(rob.x - truth).max() < 0.25 * np.abs(ols.x - truth).max()
    assert np.abs(rob.x - truth).max() < 0.03
    assert set(out) <= set(rob.downweighted.tolist())
    assert rob.converged and rob.k == 1.5 and "threshold k = 1.5" in str(rob)
    cau = lsq.adjust_robust(A, y, loss="cauchy", scale="mad")
    assert np.abs(cau.x - truth).max() < 0.03


def test_error_ellipse_and_confidence(rng):
    e = lsq.error_ellipse(np.diag([4.0, 1.0]))
    assert (e.a, e.b, e.angle) == (2.0, 1.0, 0.0)
    R = np.array([[np.cos(0.5), -np.sin(0.5)], [np.sin(0.5), np.cos(0.5)]])
    e = lsq.error_ellipse(R @ np.diag([9.0, 0.25]) @ R.T)
    assert e.a == pytest.approx(3.0) and e.b == pytest.approx(0.5) and e.angle == pytest.approx(0.5)
    e95 = lsq.error_ellipse(np.diag([4.0, 1.0]), confidence=0.95)
    assert e95.a == pytest.approx(2.0 * np.sqrt(5.991464547), rel=1e-8)
    A, y = _line(rng, 10)
    res = lsq.adjust_linear(A, y)
    ci = lsq.confidence_intervals(res, 0.95)
    assert np.all(ci[:, 0] < res.x) and np.all(res.x < ci[:, 1])
    assert (ci[0, 1] - res.x[0]) / res.std[0] == pytest.approx(2.306004135, rel=1e-8)  # t_8(0.975)


# ----------------------------------------------------------------------------- 2D transforms
def test_similarity_2d_ce597_design_and_exact_recovery(rng):
    src = rng.uniform(-100, 100, (3, 2))
    a, b, xt, yt = 0.9 * np.cos(0.3), 0.9 * np.sin(0.3), 12.0, -7.0
    dst = np.column_stack([xt + a * src[:, 0] - b * src[:, 1], yt + b * src[:, 0] + a * src[:, 1]])
    T = lsq.similarity_2d(src, dst)
    np.testing.assert_allclose(T.params, [xt, yt, a, b], atol=1e-12)
    assert T.scale == pytest.approx(0.9) and T.rotation == pytest.approx(0.3)
    # the slides' design matrix: rows (1, 0, x', -y') and (0, 1, y', x')
    np.testing.assert_allclose(T.adjustment.A[0], [1, 0, src[0, 0], -src[0, 1]])
    np.testing.assert_allclose(T.adjustment.A[1], [0, 1, src[0, 1], src[0, 0]])
    assert T.adjustment.redundancy == 2
    np.testing.assert_allclose(T.apply(src), dst, atol=1e-12)


def test_affine_2d_exact():
    src = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0]])
    M = np.array([[1.001, 0.002], [-0.003, 0.998]])
    dst = src @ M.T + [5.0, -3.0]
    T = lsq.affine_2d(src, dst)
    np.testing.assert_allclose(T.matrix, M, atol=1e-12)
    np.testing.assert_allclose(T.translation, [5.0, -3.0], atol=1e-12)
    with pytest.raises(ShapeError, match="no single rotation"):
        _ = T.rotation


# ----------------------------------------------------------------------------- nonlinear
def test_radius_of_a_circle_ce597():
    areas = np.array([78.54, 78.50, 78.58])  # three measured areas of a circle of radius ~5
    R = np.sqrt(areas.mean() / np.pi)
    for method in ("gn", "gn-armijo", "lm"):
        res = lsq.adjust_nonlinear(lambda x: np.full(3, np.pi * x[0] ** 2), [4.0], areas,
                                   jac=lambda x: np.full((3, 1), 2 * np.pi * x[0]), method=method)
        assert res.x[0] == pytest.approx(R, rel=1e-12) and res.converged
        assert res.redundancy == 2 and sum(h["accepted"] for h in res.history) == res.iterations + 1


def test_gauss_newton_and_lm_agree_and_fd_jacobian(rng):
    t = np.linspace(0, 4, 25)
    y = 3.0 * np.exp(-0.7 * t) + 0.5 + 0.001 * rng.normal(size=t.size)

    def f(x):
        return x[0] * np.exp(-x[1] * t) + x[2]

    def J(x):
        e = np.exp(-x[1] * t)
        return np.column_stack([e, -x[0] * t * e, np.ones_like(t)])

    a = lsq.adjust_nonlinear(f, [1.0, 0.3, 0.0], y, jac=J, method="gn")
    b = lsq.adjust_nonlinear(f, [1.0, 0.3, 0.0], y, jac=J, method="lm")
    c = lsq.adjust_nonlinear(f, [1.0, 0.3, 0.0], y, method="lm")  # finite differences
    np.testing.assert_allclose(a.x, b.x, rtol=1e-9)
    np.testing.assert_allclose(c.x, b.x, rtol=1e-7)
    np.testing.assert_allclose(a.std, b.std, rtol=1e-6)
    assert "Gauss-Newton" in str(a) and "converged" in str(a)


def test_divergence_and_iteration_cap_are_reported():
    t = np.linspace(0, 5, 20)
    y = np.exp(1.5 * t)

    def f(x):
        return np.exp(x[0] * t)

    with pytest.raises(ConvergenceError, match="Gauss-Newton"):
        lsq.adjust_nonlinear(f, [-3.0], y, method="gn", max_iter=200)
    ok = lsq.adjust_nonlinear(f, [-3.0], y, method="lm", max_iter=500)
    assert ok.x[0] == pytest.approx(1.5, rel=1e-10)
    with pytest.raises(ConvergenceError, match="iteration cap"):
        lsq.adjust_nonlinear(f, [-3.0], y, method="lm", max_iter=3)
    res = lsq.adjust_nonlinear(f, [-3.0], y, method="lm", max_iter=3, on_failure="return")
    assert not res.converged and "NOT converged" in str(res)
    with pytest.raises(ConvergenceError, match="not finite"), np.errstate(invalid="ignore"):
        lsq.adjust_nonlinear(lambda x: np.full(3, np.log(x[0])), [-1.0], np.ones(3))


# ----------------------------------------------------------------------------- properties
@given(st.floats(-100, 100), st.floats(0.1, 10), st.integers(0, 1000))
def test_equivariance(shift, scale, seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(12, 3))
    y = rng.normal(size=12)
    base = lsq.adjust_linear(A, y)
    c = np.array([shift, -shift, 2 * shift])
    moved = lsq.adjust_linear(A, scale * y + A @ c)
    np.testing.assert_allclose(moved.x, scale * base.x + c, rtol=1e-9, atol=1e-9 * (1 + abs(shift)))
    assert moved.sigma0 == pytest.approx(scale * base.sigma0, rel=1e-8)
    perm = rng.permutation(12)
    np.testing.assert_allclose(lsq.adjust_linear(A[perm], y[perm]).x, base.x, rtol=1e-10, atol=1e-12)
    # re-weighting all observations by the same factor changes nothing but the variance factor
    w = lsq.adjust_linear(A, y, np.full(12, scale))
    np.testing.assert_allclose(w.x, base.x, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(w.cov, base.cov, rtol=1e-8, atol=1e-14)


# ----------------------------------------------------------------------------- bad input
def test_bad_inputs():
    A = np.column_stack([np.ones(5), np.arange(5.0), 2 * np.arange(5.0)])
    with pytest.raises(DegenerateConfigurationError, match="not determined"):
        lsq.adjust_linear(A, np.arange(5.0), names=("a", "b", "c"))
    with pytest.raises(DegenerateConfigurationError, match="column 1 of A is zero"):
        lsq.adjust_linear(np.column_stack([np.ones(3), np.zeros(3)]), np.ones(3))
    with pytest.raises(TooFewPointsError, match="2 observations cannot determine 3"):
        lsq.adjust_linear(np.ones((2, 3)), np.ones(2))
    with pytest.raises(ShapeError, match="must have shape"):
        lsq.adjust_linear(np.ones((4, 2)), np.ones(3))
    with pytest.raises(ShapeError, match="positive"):
        lsq.adjust_linear(np.eye(3), np.ones(3), [1.0, 0.0, 1.0])
    with pytest.raises(ShapeError, match="positive definite"):
        lsq.adjust_linear(np.eye(2), np.ones(2), np.array([[1.0, 2.0], [2.0, 1.0]]))
    with pytest.raises(ShapeError, match="symmetric"):
        lsq.adjust_linear(np.eye(2), np.ones(2), np.array([[1.0, 0.5], [0.0, 1.0]]))
    with pytest.raises(NonFiniteError):
        lsq.adjust_linear(np.eye(2), [1.0, np.nan])
    with pytest.raises(ShapeError, match="method"):
        lsq.adjust_nonlinear(lambda x: x, [1.0], [1.0], method="newton")
    with pytest.raises(ShapeError, match="fun"):
        lsq.adjust_nonlinear(lambda x: np.ones(2), [1.0], [1.0, 2.0, 3.0])
    with pytest.raises(DegenerateConfigurationError, match="redundancy"):
        lsq.global_test(lsq.adjust_linear(np.eye(2), np.ones(2)))
    with pytest.raises(TooFewPointsError):
        lsq.similarity_2d([[0, 0]], [[1, 1]])
