"""photokit.resection: P3P (Grunert), iterative resection, RANSAC; every refdata sample solved."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from photokit import collinearity as col
from photokit import resection as rs
from photokit import rotation as rot
from photokit.datasets import load_json, resection_sample
from photokit.errors import BehindCameraError, DegenerateConfigurationError, ShapeError, TooFewPointsError


def _scene(seed, n=10, c=50.0):
    rng = np.random.default_rng(seed)
    angles = rng.uniform(-0.4, 0.4, 3) + [0, 0, rng.uniform(-np.pi, np.pi)]
    M = rot.opk_to_matrix(*angles)
    X0 = np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(300, 800)])
    X = np.column_stack([rng.uniform(-300, 300, n), rng.uniform(-300, 300, n), rng.uniform(-20, 60, n)])
    x = col.project(X, M, X0, c)
    return angles, M, X0, X, x


@settings(max_examples=40)
@given(st.integers(0, 100_000), st.floats(20, 300))
def test_p3p_contains_the_true_pose(seed, c):
    angles, M, X0, X, x = _scene(seed, 3, c)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rs.DangerCylinderWarning)
        sols = rs.p3p_grunert(x, X, c)
    assert 1 <= len(sols) <= 4
    err = min(np.abs(M2 - M).max() + np.abs(X02 - X0).max() / 1000 for M2, X02 in sols)
    assert err < 1e-7
    for M2, X02 in sols:  # every solution reproduces the three image points
        assert rot.is_rotation(M2)
        np.testing.assert_allclose(col.project(X, M2, X02, c, allow_behind=True), x, atol=1e-7)


def test_grunert_quartic_matches_sympy_resultant():
    import sympy as sp

    u, v = sp.symbols("u v")
    a, b, c, ca, cb, cg = 3.1, 2.7, 2.2, 0.93, 0.91, 0.95
    # scale-free form (s1 eliminated):
    #   b^2 (u^2 + v^2 - 2uv ca) = a^2 (1 + v^2 - 2 v cb),  b^2 (1 + u^2 - 2u cg) = c^2 (1 + v^2 - 2 v cb)
    e1 = sp.nsimplify(b**2) * (u**2 + v**2 - 2 * u * v * sp.nsimplify(ca)) - sp.nsimplify(a**2) * (
        1 + v**2 - 2 * v * sp.nsimplify(cb))
    e2 = sp.nsimplify(b**2) * (1 + u**2 - 2 * u * sp.nsimplify(cg)) - sp.nsimplify(c**2) * (
        1 + v**2 - 2 * v * sp.nsimplify(cb))
    # eliminate u^2 to make e2 - e1 linear in u, then substitute back
    lin = sp.expand(e2 - e1)  # linear in u
    usol = sp.solve(lin, u)[0]
    quartic = sp.Poly(sp.numer(sp.together(e1.subs(u, usol))), v)
    ours = rs.grunert_coefficients(a, b, c, ca, cb, cg)
    theirs = np.array([float(co) for co in quartic.all_coeffs()])
    assert len(theirs) == 5
    np.testing.assert_allclose(ours / ours[0], theirs / theirs[0], rtol=1e-10)


def test_p3p_dewitt_sample_and_the_fourth_point():
    d = load_json("p3p_on_dewitt_sample")["input"]
    pts, chk = d["points"], d["check_points_for_disambiguation"]
    x = np.array([v[:2] for v in pts.values()])
    X = np.array([v[2:] for v in pts.values()])
    sols = rs.p3p_grunert(x, X, d["f_mm"])
    assert 2 <= len(sols) <= 4
    xc = np.array([v[:2] for v in chk.values()])
    Xc = np.array([v[2:] for v in chk.values()])
    M, X0, rms = rs.select_solution(sols, xc, Xc, d["f_mm"])
    assert rms < 0.02  # mm: the right solution reprojects the check points to measurement precision
    full = rs.resect(np.vstack([x, xc]), np.vstack([X, Xc]), d["f_mm"])
    assert np.abs(X0 - full.X0).max() < 1.0 and np.abs(M - full.M).max() < 1e-3


def test_danger_cylinder_warning():
    # three points on a circle of radius 100 in z = 0; the centre on the cylinder x^2 + y^2 = 100^2
    t = np.deg2rad([0.0, 100.0, 230.0])
    X = np.column_stack([100 * np.cos(t), 100 * np.sin(t), np.zeros(3)])
    X0 = np.array([100 * np.cos(0.7), 100 * np.sin(0.7), 150.0])
    d = X.mean(0) - X0
    M = rot.nearest_rotation(np.array([np.cross([0, 0, 1.0], -d), np.cross(-d, np.cross([0, 0, 1.0], -d)), -d])
                             / np.linalg.norm([np.cross([0, 0, 1.0], -d), np.cross(-d, np.cross([0, 0, 1.0], -d)),
                                               -d], axis=1)[:, None])
    x = col.project(X, M, X0, 50.0)
    with pytest.warns(rs.DangerCylinderWarning, match="danger cylinder"):
        rs.p3p_grunert(x, X, 50.0)


@settings(max_examples=30)
@given(st.integers(0, 100_000))
def test_resect_exact_from_automatic_initial_values(seed):
    angles, M, X0, X, x = _scene(seed, 8)
    r = rs.resect(x, X, 50.0)
    np.testing.assert_allclose(r.M, M, atol=1e-9)
    np.testing.assert_allclose(r.X0, X0, atol=1e-6)
    assert r.redundancy == 10 and r.sigma0 < 1e-8


def test_resect_with_noise_precision_is_honest():
    """Over many noisy repetitions the spread of the estimates matches the reported covariance."""
    angles, M, X0, X, x = _scene(11, 12)
    rng = np.random.default_rng(0)
    est, covs = [], []
    for _ in range(300):
        r = rs.resect(x + 0.005 * rng.normal(size=x.shape), X, 50.0, weights=np.full(12, 1 / 0.005**2))
        est.append(np.r_[r.angles, r.X0])
        covs.append(r.adjustment.Qxx)  # a priori sigma0 = 1 with these weights
    est = np.array(est)
    ratio = est.std(axis=0) / np.sqrt(np.diag(np.mean(covs, axis=0)))
    assert np.all((0.85 < ratio) & (ratio < 1.15)), ratio


def test_ransac_resection_with_outliers():
    angles, M, X0, X, x = _scene(21, 40)
    rng = np.random.default_rng(1)
    x = x + 0.003 * rng.normal(size=x.shape)
    bad = rng.choice(40, 12, replace=False)
    x[bad] += rng.uniform(1, 5, (12, 2)) * rng.choice([-1, 1], (12, 2))
    with pytest.raises(Exception):  # noqa: B017 -- plain least squares is pulled away (or fails)
        r = rs.resect(x, X, 50.0)
        assert np.abs(r.X0 - X0).max() < 0.5
    res = rs.resect_ransac(x, X, 50.0, threshold=0.02, rng=0)
    assert set(np.flatnonzero(~res.inliers)) == set(bad)
    assert np.abs(res.resection.X0 - X0).max() < 0.5
    assert "inliers" in str(res)


# ----------------------------------------------------------------------------- the refdata samples
def test_dewitt_sample():
    s = resection_sample("dewitt_resect_sample")
    r = rs.resect(s["x"], s["X"], s["c"])
    assert r.redundancy == 4
    assert r.sigma0 < 0.01  # mm
    # resect.c prints sqrt(v'v / 2n), a known bug; ours divides by the redundancy 2n - 6
    dewitt_s0 = np.sqrt(r.adjustment.vtpv / (2 * len(s["x"])))
    assert r.sigma0 == pytest.approx(dewitt_s0 * np.sqrt(10 / 4))
    assert 600 < r.X0[2] < 620 and abs(np.rad2deg(r.kappa) - 102.8) < 0.1


def test_wolf_4pt_is_dewitt_shifted_by_37m():
    w = resection_sample("wolf_resection_4pt")
    init = w["raw"]["input"]["initial_approximations_used_in_homework"]
    q0 = [np.deg2rad(init["omega_deg"]), np.deg2rad(init["phi_deg"]), np.deg2rad(init["kappa_deg"]),
          init["XL"], init["YL"], init["ZL"]]
    a = rs.resect(w["x"], w["X"], w["c"], initial=q0)
    b = rs.resect(w["x"], w["X"], w["c"])  # automatic (P3P) initial values: the same solution
    np.testing.assert_allclose(a.X0, b.X0, atol=1e-6)
    d = resection_sample("dewitt_resect_sample")
    rd = rs.resect(d["x"][:4], d["X"][:4], d["c"])
    # Wolf's ground coordinates are DeWitt's rounded to mm and raised by 37.000 m
    np.testing.assert_allclose(a.X0 - rd.X0, [0.0, 0.0, 37.0], atol=0.01)
    np.testing.assert_allclose(a.angles, rd.angles, atol=1e-5)
    assert a.redundancy == 2


def test_mikhail_sample():
    s = resection_sample("mikhail_resection_jeffwalton")
    init = s["raw"]["input"]["initial_eo"]
    r = rs.resect(s["x"], s["X"], s["c"], initial=[init[k] for k in ("omega", "phi", "kappa", "XL", "YL", "ZL")])
    r2 = rs.resect(s["x"], s["X"], s["c"])
    np.testing.assert_allclose(r.X0, r2.X0, atol=1e-6)
    assert r.redundancy == 4 and r.sigma0 < 0.05
    assert abs(r.X0[2] - 191) > 300  # a real flying height above the ~190 m terrain


def test_cn_textbook_phi_omega_kappa():
    s = resection_sample("cn_textbook_resection_phi_omega_kappa")
    r = rs.resect(s["x"], s["X"], s["c"])
    phi, omega, kappa = rot.matrix_to_pok(r.M)
    np.testing.assert_allclose(rot.pok_to_matrix(phi, omega, kappa), r.M, atol=1e-12)
    # near-vertical photo: all tilts small in both conventions, the same centre either way
    assert max(abs(phi), abs(omega)) < 0.05 and abs(np.rad2deg(kappa)) < 5
    assert r.redundancy == 2 and r.sigma0 < 0.05
    assert 5500 < r.X0[2] - s["X"][:, 2].mean() < 6500  # ~1:40 000 with f = 153 mm over mountains


# ----------------------------------------------------------------------------- bad input
def test_bad_inputs():
    angles, M, X0, X, x = _scene(3, 6)
    with pytest.raises(TooFewPointsError, match="at least 3"):
        rs.resect(x[:2], X[:2], 50.0)
    with pytest.raises(TooFewPointsError, match="up to four"):
        rs.resect(x[:3], X[:3], 50.0)
    assert rs.resect(x[:3], X[:3], 50.0, initial=np.r_[angles, X0] + 0.01).redundancy == 0
    with pytest.raises(ShapeError, match="same number"):
        rs.resect(x, X[:5], 50.0)
    with pytest.raises(ValueError, match="NaN"):
        rs.resect(np.where(x == x[0, 0], np.nan, x), X, 50.0)
    with pytest.raises(DegenerateConfigurationError, match="collinear"):
        rs.p3p_grunert(x[:3], np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2.0]]), 50.0)
    with pytest.raises(TooFewPointsError):
        rs.p3p_grunert(x[:2], X[:2], 50.0)
    # image points of a camera 500 m *below* the ground: the collinearity equations fit them, but the
    # control points lie behind that camera, so the result is refused, not returned
    Xg = np.column_stack([np.linspace(-200, 200, 6), np.array([-150, 150, -100, 100, 0, 50.0]), np.zeros(6)])
    below = np.array([0.0, 0.0, -500.0])
    xb = col.project(Xg, np.eye(3), below, 50.0, allow_behind=True)
    with pytest.raises(BehindCameraError, match="behind"):
        rs.resect(xb, Xg, 50.0, initial=[0.01, -0.01, 0.0, 5.0, -5.0, -480.0])
