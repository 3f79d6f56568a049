"""photokit.dlt: exact recovery, normalisation, L1..L11, coplanarity, refinement; VGG Merton College."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from photokit import camera as cam
from photokit import collinearity as col
from photokit import dlt
from photokit.datasets import load_merton
from photokit.errors import DegenerateConfigurationError, ShapeError, TooFewPointsError
from photokit.rotation import euler_to_matrix, opk_to_matrix


def _camera(seed):
    rng = np.random.default_rng(seed)
    K = cam.calibration_matrix(rng.uniform(300, 3000), rng.uniform(-50, 50), rng.uniform(-50, 50),
                               shear=rng.uniform(-1e-3, 1e-3), scale_diff=rng.uniform(-0.01, 0.01))
    R = euler_to_matrix(*rng.uniform(-np.pi, np.pi, 3))
    X0 = rng.normal(size=3) * 10
    Xc = rng.uniform(-1, 1, (20, 3)) * [2, 2, 1] + [0, 0, 8]  # points in front, camera frame
    X = (Xc - 0) @ R + X0  # object = R^T Xc + X0
    return K, R, X0, X


def _same_up_to_scale(P, Q):
    P = P / np.linalg.norm(P) * np.sign(np.linalg.det(P[:, :3]))
    Q = Q / np.linalg.norm(Q) * np.sign(np.linalg.det(Q[:, :3]))
    return np.abs(P - Q).max()


@given(st.integers(0, 10_000))
def test_dlt_exact_any_camera(seed):
    K, R, X0, X = _camera(seed)
    P = col.projection_matrix(K, R, X0)
    x = col.project_homogeneous(P, X)
    Pd = dlt.dlt(x, X)
    assert _same_up_to_scale(Pd, P) < 1e-8
    K2, R2, X02 = col.decompose_projection(Pd)
    np.testing.assert_allclose(K2, K, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(R2, R, atol=1e-8)
    np.testing.assert_allclose(X02, X0, atol=1e-6 * (1 + np.abs(X0).max()))


def test_dlt_is_invariant_to_units():
    K, R, X0, X = _camera(3)
    P = col.projection_matrix(K, R, X0)
    x = col.project_homogeneous(P, X) + np.random.default_rng(0).normal(size=(20, 2)) * 0.3
    a = dlt.dlt(x, X)
    S = np.diag([1000.0, 1000.0, 1000.0, 1.0])  # object in mm instead of m
    b = dlt.dlt(x, X * 1000.0) @ S
    assert _same_up_to_scale(a, b) < 1e-9


def test_dlt_parameters_round_trip():
    K, R, X0, X = _camera(5)
    P = col.projection_matrix(K, R, X0)
    L = dlt.dlt_parameters(P)
    assert L.shape == (11,)
    P2 = dlt.projection_from_dlt_parameters(L)
    np.testing.assert_allclose(col.project_homogeneous(P2, X), col.project_homogeneous(P, X), atol=1e-9)
    # the classical form x = (L1 X + L2 Y + L3 Z + L4) / (L9 X + L10 Y + L11 Z + 1)
    Xi = X[0]
    den = L[8] * Xi[0] + L[9] * Xi[1] + L[10] * Xi[2] + 1
    assert (L[0] * Xi[0] + L[1] * Xi[1] + L[2] * Xi[2] + L[3]) / den == pytest.approx(
        col.project_homogeneous(P, X[:1])[0, 0])
    Pz = P.copy()
    Pz[2, 3] = 0
    with pytest.raises(DegenerateConfigurationError, match="principal plane"):
        dlt.dlt_parameters(Pz)


def test_photogrammetric_dlt_recovers_interior_and_exterior_orientation():
    rng = np.random.default_rng(8)
    M = opk_to_matrix(0.02, -0.03, 1.2)
    X0 = np.array([500.0, 500.0, 1500.0])
    X = np.column_stack([rng.uniform(0, 1000, 12), rng.uniform(0, 1000, 12), rng.uniform(0, 150, 12)])
    x = col.project(X, M, X0, 153.167, 0.01, -0.02)
    io, M2, X02 = col.decompose_photogrammetric(dlt.dlt(x, X))
    assert io.c == pytest.approx(153.167, rel=1e-8) and io.xp == pytest.approx(0.01, abs=1e-6)
    np.testing.assert_allclose(M2, M, atol=1e-10)
    np.testing.assert_allclose(X02, X0, atol=1e-6)


def test_coplanar_control_is_detected():
    rng = np.random.default_rng(2)
    X = np.column_stack([rng.uniform(0, 1000, 10), rng.uniform(0, 1000, 10), np.zeros(10)])
    x = col.project(X, opk_to_matrix(0.05, 0.02, 0.3), [500, 500, 1500.0], 150.0)
    with pytest.raises(DegenerateConfigurationError, match="coplanar"):
        dlt.dlt(x, X)
    X[:, 2] = rng.normal(size=10) * 1e-3  # 1 mm of relief over 1 km: still degenerate
    with pytest.raises(DegenerateConfigurationError, match="coplanar"):
        dlt.dlt(col.project(X, opk_to_matrix(0.05, 0.02, 0.3), [500, 500, 1500.0], 150.0), X)


def test_bad_inputs():
    with pytest.raises(TooFewPointsError, match="at least 6"):
        dlt.dlt(np.zeros((5, 2)), np.random.default_rng(0).normal(size=(5, 3)))
    with pytest.raises(ShapeError, match="same number"):
        dlt.dlt(np.zeros((7, 2)), np.zeros((6, 3)))
    with pytest.raises(ValueError, match="NaN"):
        dlt.dlt(np.full((6, 2), np.nan), np.random.default_rng(0).normal(size=(6, 3)))


def test_merton_college_dlt_against_the_given_cameras():
    m = load_merton()
    for v in range(3):
        seen = m["index"][:, v] >= 0
        x = m["corners"][v][m["index"][seen, v]]
        X = m["X"][seen]
        P = dlt.dlt(x, X)
        assert _same_up_to_scale(P, m["P"][v]) < 1e-4
        fit = dlt.refine_projection(P, x, X)
        rms_given = np.sqrt(np.mean((col.project_homogeneous(m["P"][v], X) - x) ** 2))
        assert fit.rms <= rms_given * (1 + 1e-6)  # refined is at least as good as VGG's own
        assert 0.1 < fit.rms < 0.2  # pixels per coordinate
        K, R, _ = col.decompose_projection(fit.P)
        assert K[0, 0] > 0 and np.linalg.det(R) == pytest.approx(1.0)
