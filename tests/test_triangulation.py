"""photokit.triangulation: linear, optimal (Hartley-Sturm), N-view, space intersection; Merton College."""

from __future__ import annotations

import numpy as np
import pytest

from photokit import collinearity as col
from photokit import triangulation as tr
from photokit import twoview as tv
from photokit.datasets import load_merton
from photokit.errors import DegenerateConfigurationError, ShapeError, TooFewPointsError
from photokit.rotation import opk_to_matrix


def _cameras(rng, V=3):
    K = np.array([[900.0, 0, 400], [0, 900, 300], [0, 0, 1]])
    Ps = []
    for k in range(V):
        R = opk_to_matrix(*(0.05 * rng.normal(size=3)))
        C = np.array([1.0 * k, 0.2 * rng.normal(), 0.0])
        Ps.append(col.projection_matrix(K, R, C))
    X = rng.uniform(-2, 2, (25, 3)) + [1, 0, 10]
    return Ps, X


def test_linear_and_nview_exact():
    rng = np.random.default_rng(0)
    Ps, X = _cameras(rng)
    xs = [col.project_homogeneous(P, X) for P in Ps]
    np.testing.assert_allclose(tr.triangulate_linear(Ps, xs), X, atol=1e-9)
    T = tr.triangulate_nview(Ps, xs)
    np.testing.assert_allclose(T.X, X, atol=1e-10)
    assert T.rms < 1e-9 and T.cov.shape == (25, 3, 3)


def test_opencv_triangulation_peer():
    cv2 = pytest.importorskip("cv2")
    rng = np.random.default_rng(1)
    Ps, X = _cameras(rng, 2)
    xs = [col.project_homogeneous(P, X) for P in Ps]
    Xh = cv2.triangulatePoints(Ps[0], Ps[1], xs[0].T, xs[1].T)
    np.testing.assert_allclose(tr.triangulate_linear(Ps, xs), (Xh[:3] / Xh[3]).T, atol=1e-8)
    # with noise the two algebraic minimisers differ (photokit normalises the images), at noise level
    xn = [x + 0.2 * rng.normal(size=x.shape) for x in xs]
    Xh = cv2.triangulatePoints(Ps[0], Ps[1], xn[0].T, xn[1].T)
    assert np.abs(tr.triangulate_linear(Ps, xn) - (Xh[:3] / Xh[3]).T).max() < 1e-3


def test_optimal_beats_linear_and_satisfies_the_epipolar_constraint():
    rng = np.random.default_rng(2)
    Ps, X = _cameras(rng, 2)
    xs = [col.project_homogeneous(P, X) + 0.5 * rng.normal(size=(25, 2)) for P in Ps]
    Xo, c1, c2 = tr.triangulate_optimal(Ps[0], Ps[1], *xs)
    F = tv.fundamental_from_projections(*Ps)
    assert tv.epipolar_distances(F, c1, c2).max() < 1e-8
    moved_opt = np.sum((c1 - xs[0]) ** 2 + (c2 - xs[1]) ** 2)
    Xl = tr.triangulate_linear(Ps, xs)
    moved_lin = sum(np.sum((col.project_homogeneous(P, Xl) - x) ** 2) for P, x in zip(Ps, xs, strict=True))
    assert moved_opt <= moved_lin * (1 + 1e-9)
    # for two views the optimal correction is the minimum of the reprojection error: = N-view GN
    T = tr.triangulate_nview(Ps, xs)
    np.testing.assert_allclose(Xo, T.X, atol=1e-6)


def test_space_intersection_with_covariance():
    rng = np.random.default_rng(3)
    c = 153.0
    Ms = [opk_to_matrix(0.01, -0.02, 0.0), opk_to_matrix(-0.01, 0.015, 0.01), opk_to_matrix(0.0, 0.01, -0.02)]
    X0s = [np.array([0.0, 0.0, 1500.0]), np.array([600.0, 10.0, 1505.0]), np.array([1200.0, -5.0, 1498.0])]
    X = np.column_stack([rng.uniform(300, 900, 20), rng.uniform(-400, 400, 20), rng.uniform(0, 50, 20)])
    sig = 0.005
    trials = []
    for _ in range(200):
        xs = [col.project(X, M, X0, c) + sig * rng.normal(size=(20, 2)) for M, X0 in zip(Ms, X0s, strict=True)]
        trials.append(tr.space_intersection(xs, Ms, X0s, c).X)
    xs = [col.project(X, M, X0, c) for M, X0 in zip(Ms, X0s, strict=True)]
    ref = tr.space_intersection(xs, Ms, X0s, c, sigma=sig)
    np.testing.assert_allclose(ref.X, X, atol=1e-8)
    emp = np.array(trials).std(axis=0)
    # the predicted precision sigma^2 Qxx, from one noisy run (cov = sigma0^2 Qxx there)
    one = tr.space_intersection([x + sig * rng.normal(size=x.shape) for x in xs], Ms, X0s, c)
    pred = np.sqrt(np.diagonal(one.cov, axis1=1, axis2=2) / one.sigma0[:, None] ** 2) * sig
    assert 0.85 < np.median(emp / pred) < 1.15
    assert np.all(ref.angles > np.deg2rad(10))


def test_nearly_parallel_rays_are_reported():
    K = np.eye(3)
    P1 = np.hstack([K, np.zeros((3, 1))])
    P2 = np.hstack([K, [[-1e-4], [0.0], [0.0]]])  # a 0.1 mm base at 10 m
    X = np.array([[0.0, 0.0, 10.0], [0.5, 0.2, 12.0]])
    xs = [col.project_homogeneous(P, X) for P in (P1, P2)]
    with pytest.raises(DegenerateConfigurationError, match="nearly parallel"):
        tr.triangulate_linear([P1, P2], xs)
    assert tr.triangulate_linear([P1, P2], xs, min_angle=0.0).shape == (2, 3)


def test_merton_college_points():
    m = load_merton()
    all3 = np.all(m["index"] >= 0, axis=1)
    xs = [m["corners"][v][m["index"][all3, v]] for v in range(3)]
    X = tr.triangulate_nview(m["P"], xs)
    d = np.linalg.norm(X.X - m["X"][all3], axis=1)
    assert np.median(d) < 1e-3  # VGG's points are their own least-squares triangulation
    assert X.rms < 0.2
    both = (m["index"][:, 0] >= 0) & (m["index"][:, 1] >= 0) & (m["index"][:, 2] < 0)
    Xo, _, _ = tr.triangulate_optimal(m["P"][0], m["P"][1], m["corners"][0][m["index"][both, 0]],
                                      m["corners"][1][m["index"][both, 1]])
    assert np.median(np.linalg.norm(Xo - m["X"][both], axis=1)) < 1e-4


def test_bad_inputs():
    P = np.hstack([np.eye(3), np.zeros((3, 1))])
    with pytest.raises(TooFewPointsError):
        tr.triangulate_linear([P], [np.zeros((3, 2))])
    with pytest.raises(ShapeError, match="one image point array per camera"):
        tr.triangulate_linear([P, P], [np.zeros((3, 2))])
    with pytest.raises(ShapeError, match="same number of points"):
        tr.triangulate_linear([P, P], [np.zeros((3, 2)), np.zeros((4, 2))])
    with pytest.raises(ValueError, match="NaN"):
        tr.triangulate_linear([P, P], [np.full((3, 2), np.nan), np.zeros((3, 2))])
