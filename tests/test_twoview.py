"""photokit.twoview: F (8/7 points), E (5 points), decomposition and cheirality, relative orientation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from photokit import collinearity as col
from photokit import twoview as tv
from photokit.datasets import load_json, load_merton
from photokit.errors import DegenerateConfigurationError, ShapeError, TooFewPointsError
from photokit.rotation import euler_to_matrix, opk_to_matrix, skew


def _pair(seed, n=30):
    rng = np.random.default_rng(seed)
    R = euler_to_matrix(*rng.uniform(-0.3, 0.3, 3))
    t = rng.normal(size=3)
    t /= np.linalg.norm(t)
    X = rng.uniform(-2, 2, (n, 3)) + [0, 0, 8]
    X2 = X @ R.T + t
    return R, t, X, X[:, :2] / X[:, 2:], X2[:, :2] / X2[:, 2:]


def _same(A, B):
    A, B = A / np.linalg.norm(A), B / np.linalg.norm(B)
    return min(np.abs(A - B).max(), np.abs(A + B).max())


@given(st.integers(0, 10_000))
def test_eight_point_exact_and_rank_two(seed):
    R, t, X, x1, x2 = _pair(seed)
    K = np.array([[800.0, 0, 320], [0, 780, 240], [0, 0, 1]])
    u1 = x1 @ K[:2, :2].T + K[:2, 2]
    u2 = x2 @ K[:2, :2].T + K[:2, 2]
    F = tv.fundamental_8pt(u1, u2)
    assert np.linalg.matrix_rank(F, tol=1e-10) == 2
    assert tv.epipolar_distances(F, u1, u2).max() < 1e-7
    E = tv.essential_from_fundamental(F, K)
    assert _same(E, skew(t) @ R) < 1e-7


def test_eight_point_opencv_peer():
    cv2 = pytest.importorskip("cv2")
    rng = np.random.default_rng(3)
    R, t, X, x1, x2 = _pair(3, 40)
    u1, u2 = 800 * x1 + 320 + 0.3 * rng.normal(size=x1.shape), 800 * x2 + 240 + 0.3 * rng.normal(size=x2.shape)
    F = tv.fundamental_8pt(u1, u2)
    Fc, _ = cv2.findFundamentalMat(u1, u2, cv2.FM_8POINT)
    assert _same(F, Fc) < 1e-6


def test_seven_point_contains_the_truth():
    R, t, X, x1, x2 = _pair(7, 7)
    sols = tv.fundamental_7pt(x1, x2)
    assert len(sols) in (1, 3)
    assert min(_same(F, skew(t) @ R) for F in sols) < 1e-8
    for F in sols:
        assert abs(np.linalg.det(F)) < 1e-10


@settings(max_examples=50)
@given(st.integers(0, 100_000))
def test_five_point_contains_the_truth(seed):
    R, t, X, x1, x2 = _pair(seed, 5)
    sols = tv.essential_5pt(x1, x2)
    assert 1 <= len(sols) <= 10
    assert min(_same(E, skew(t) @ R) for E in sols) < 1e-7
    for E in sols:  # every solution is an essential matrix through the five points
        s = np.linalg.svd(E, compute_uv=False)
        assert s[2] < 1e-10 and abs(s[0] - s[1]) < 1e-10  # roots are Newton-polished: ~1e-16 measured
        h1, h2 = np.c_[x1, np.ones(5)], np.c_[x2, np.ones(5)]
        assert np.abs(np.einsum("ni,ij,nj->n", h2, E, h1)).max() < 1e-9


def test_decompose_and_cheirality_and_opencv_peer():
    R, t, X, x1, x2 = _pair(11)
    E = skew(t) @ R
    poses = tv.decompose_essential(E)
    assert len(poses) == 4
    for Ri, ti in poses:
        assert np.linalg.det(Ri) == pytest.approx(1.0) and _same(skew(ti) @ Ri, E) < 1e-12
    Rb, tb, good = tv.relative_pose(E, x1, x2)
    np.testing.assert_allclose(Rb, R, atol=1e-10)
    np.testing.assert_allclose(tb, t, atol=1e-10)
    assert good.all()
    # exactly one of the four has the points in front of both cameras
    fronts = [tv._depths(Ri, ti, x1, x2) for Ri, ti in poses]
    assert sum(((z1 > 0) & (z2 > 0)).all() for z1, z2, _ in fronts) == 1
    cv2 = pytest.importorskip("cv2")
    _, Rc, tc, _ = cv2.recoverPose(E, x1, x2, np.eye(3))
    np.testing.assert_allclose(Rc, R, atol=1e-8)
    np.testing.assert_allclose(tc.ravel(), t, atol=1e-8)


def test_planar_scene_and_pure_rotation_are_reported():
    rng = np.random.default_rng(5)
    R = euler_to_matrix(0.1, -0.05, 0.2)
    Xp = np.column_stack([rng.uniform(-2, 2, 20), rng.uniform(-2, 2, 20), np.full(20, 8.0)])
    X2 = Xp @ R.T + [1.0, 0.0, 0.0]
    with pytest.raises(DegenerateConfigurationError, match="planar"):
        tv.fundamental_8pt(Xp[:, :2] / Xp[:, 2:], X2[:, :2] / X2[:, 2:])
    X = rng.uniform(-2, 2, (20, 3)) + [0, 0, 8]
    Xr = X @ R.T  # no translation
    with pytest.raises(DegenerateConfigurationError, match="rotated"):
        tv.fundamental_8pt(X[:, :2] / X[:, 2:], Xr[:, :2] / Xr[:, 2:])


def test_epipoles_and_lines():
    R, t, X, x1, x2 = _pair(2)
    F = skew(t) @ R
    e1, e2 = tv.epipoles(F)
    np.testing.assert_allclose(F @ e1, 0, atol=1e-12)
    np.testing.assert_allclose(F.T @ e2, 0, atol=1e-12)
    # e2 is the image of camera 1's centre in camera 2: t
    assert _same(e2, t) < 1e-12
    L = tv.epipolar_lines(F, x1)
    np.testing.assert_allclose(np.hypot(L[:, 0], L[:, 1]), 1.0)
    np.testing.assert_allclose(np.sum(L * np.c_[x2, np.ones(len(x2))], axis=1), 0, atol=1e-12)


def test_merton_college():
    m = load_merton()
    both = (m["index"][:, 0] >= 0) & (m["index"][:, 1] >= 0)
    a = m["corners"][0][m["index"][both, 0]]
    b = m["corners"][1][m["index"][both, 1]]
    F = tv.fundamental_8pt(a, b)
    Fg = tv.fundamental_from_projections(m["P"][0], m["P"][1])
    d = tv.epipolar_distances(F, a, b)
    assert np.median(d) < 0.3 and np.median(tv.epipolar_distances(Fg, a, b)) < 0.3  # pixels
    # relative pose from the correspondences against the given cameras
    K1, R1, C1 = col.decompose_projection(m["P"][0])
    K2, R2, C2 = col.decompose_projection(m["P"][1])
    n1 = (np.c_[a, np.ones(len(a))] @ np.linalg.inv(K1).T)[:, :2]
    n2 = (np.c_[b, np.ones(len(b))] @ np.linalg.inv(K2).T)[:, :2]
    E = tv.essential_matrix(n1, n2)
    R, t, good = tv.relative_pose(E, n1, n2)
    R_true = R2 @ R1.T
    t_true = R2 @ (C1 - C2)
    ang = np.arccos(np.clip((np.trace(R.T @ R_true) - 1) / 2, -1, 1))
    assert np.rad2deg(ang) < 0.5
    assert np.rad2deg(np.arccos(t @ t_true / np.linalg.norm(t_true))) < 2.0
    assert good.mean() > 0.95


def test_wolf_relative_orientation_dewitt_sample():
    d = load_json("dewitt_relor_sample")["input"]
    p = np.array(list(d["points_xl_yl_xr_yr"].values()))
    ro = tv.relative_orientation(p[:, :2], p[:, 2:], d["f_mm"])
    assert ro.redundancy == 1 and ro.bx == pytest.approx(np.mean(p[:, 0] - p[:, 2]))
    assert ro.sigma0 < 0.01 and ro.model_points.shape == (6, 3)
    assert ro.cov.shape == (5, 5) and np.all(ro.std > 0)
    # the model reprojects into both photos with the estimated orientation
    xl = col.project(ro.model_points, np.eye(3), [0, 0, d["f_mm"]], d["f_mm"])
    xr = col.project(ro.model_points, ro.M_right, ro.X0_right, d["f_mm"])
    np.testing.assert_allclose(np.c_[xl, xr], p - ro.residuals, atol=1e-9)
    cop = tv.relative_orientation(p[:, :2], p[:, 2:], d["f_mm"], method="coplanarity")
    np.testing.assert_allclose([cop.by, cop.bz], [ro.by, ro.bz], atol=0.01)
    np.testing.assert_allclose([cop.omega, cop.phi, cop.kappa], [ro.omega, ro.phi, ro.kappa], atol=5e-5)
    assert "bx = 91.982500 (fixed)" in str(ro)


def test_relative_orientation_recovers_a_synthetic_pair():
    rng = np.random.default_rng(1)
    c = 152.0
    by, bz, w, p, k = 1.5, -2.0, 0.02, -0.015, 0.03
    bx = 90.0
    Xm = np.column_stack([rng.uniform(-10, 100, 12), rng.uniform(-90, 90, 12), rng.uniform(-8, 8, 12)])
    xl = col.project(Xm, np.eye(3), [0, 0, c], c)
    xr = col.project(Xm, opk_to_matrix(w, p, k), [bx, by, c + bz], c)
    ro = tv.relative_orientation(xl, xr, c, bx=bx)
    np.testing.assert_allclose([ro.by, ro.bz, ro.omega, ro.phi, ro.kappa], [by, bz, w, p, k], atol=1e-8)
    np.testing.assert_allclose(ro.model_points, Xm, atol=1e-7)


def test_bad_inputs():
    R, t, X, x1, x2 = _pair(0)
    with pytest.raises(TooFewPointsError, match="at least 8"):
        tv.fundamental_8pt(x1[:7], x2[:7])
    with pytest.raises(ShapeError, match="same number"):
        tv.fundamental_8pt(x1, x2[:-1])
    with pytest.raises(ShapeError, match="exactly 5"):
        tv.essential_5pt(x1[:6], x2[:6])
    with pytest.raises(ValueError, match="NaN"):
        tv.fundamental_8pt(np.where(x1 == x1[0, 0], np.nan, x1), x2)
    with pytest.raises(DegenerateConfigurationError, match="rank < 2"):
        tv.decompose_essential(np.diag([1.0, 0.0, 0.0]))
    d = load_json("dewitt_relor_sample")["input"]
    p = np.array(list(d["points_xl_yl_xr_yr"].values()))
    with pytest.raises(DegenerateConfigurationError, match="parallaxes"):
        tv.relative_orientation(p[:, 2:], p[:, :2], d["f_mm"])  # photos swapped
