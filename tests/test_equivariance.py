"""Equivariance under similarity transformations of object space: moving, turning and scaling the
world moves, turns and scales every estimate the same way (and leaves image quantities alone)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from photokit import collinearity as col
from photokit import resection as rs
from photokit import similarity as sim
from photokit import triangulation as tr
from photokit import twoview as tv
from photokit.rotation import euler_to_matrix, opk_to_matrix

similarities = st.tuples(st.floats(0.2, 5.0), st.tuples(*[st.floats(-3.0, 3.0)] * 3),
                         st.tuples(*[st.floats(-1e3, 1e3)] * 3))


def _apply(simi, X):
    s, a, T = simi
    return s * np.asarray(X) @ euler_to_matrix(*a).T + np.asarray(T)


def _scene(seed, n=10):
    rng = np.random.default_rng(seed)
    M = opk_to_matrix(*rng.uniform(-0.2, 0.2, 3))
    X0 = np.array([0.0, 0.0, 600.0]) + rng.normal(size=3) * 20
    X = np.column_stack([rng.uniform(-300, 300, n), rng.uniform(-300, 300, n), rng.uniform(-30, 30, n)])
    return M, X0, X, col.project(X, M, X0, 50.0)


@settings(max_examples=25)
@given(similarities, st.integers(0, 1000))
def test_resection_is_equivariant(simi, seed):
    M, X0, X, x = _scene(seed)
    s, a, T = simi
    R = euler_to_matrix(*a)
    r = rs.resect(x, _apply(simi, X), 50.0)
    np.testing.assert_allclose(r.X0, _apply(simi, X0), atol=1e-6 * (1 + s * 1e3))
    np.testing.assert_allclose(r.M, M @ R.T, atol=1e-8)
    np.testing.assert_allclose(r.residuals, 0, atol=1e-8)


@settings(max_examples=25)
@given(similarities, st.integers(0, 1000))
def test_triangulation_is_equivariant(simi, seed):
    rng = np.random.default_rng(seed)
    K = np.array([[800.0, 0, 320], [0, 800, 240], [0, 0, 1]])
    Ps = [col.projection_matrix(K, euler_to_matrix(*(0.05 * rng.normal(size=3))), [k * 1.0, 0.1 * k, 0.0])
          for k in range(3)]
    X = rng.uniform(-2, 2, (12, 3)) + [1, 0, 10]
    xs = [col.project_homogeneous(P, X) + 0.2 * rng.normal(size=(12, 2)) for P in Ps]
    s, a, T = simi
    H = np.eye(4)
    H[:3, :3] = s * euler_to_matrix(*a)
    H[:3, 3] = T
    Ps2 = [P @ np.linalg.inv(H) for P in Ps]  # the same cameras in the transformed world
    tol = 1e-6 * (1 + s * 10 + np.abs(T).max())
    # the reprojection-error estimate is equivariant, noise or not
    np.testing.assert_allclose(tr.triangulate_nview(Ps2, xs).X, _apply(simi, tr.triangulate_nview(Ps, xs).X),
                               rtol=1e-6, atol=tol)
    # the linear (algebraic) one only without noise: its cost depends on the frame (Hartley & Sturm)
    exact = [col.project_homogeneous(P, X) for P in Ps]
    np.testing.assert_allclose(tr.triangulate_linear(Ps2, exact), _apply(simi, X), rtol=1e-6, atol=tol)


@settings(max_examples=25)
@given(similarities, st.integers(0, 1000))
def test_helmert_is_equivariant(simi, seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(8, 3)) * 50
    X = _apply((1.3, (0.1, 0.2, -0.3), (5.0, 6.0, 7.0)), x) + 0.01 * rng.normal(size=(8, 3))
    h = sim.helmert_3d(x, X)
    h2 = sim.helmert_3d(x, _apply(simi, X))
    s = simi[0]
    assert abs(h2.s - s * h.s) < 1e-8 * s * h.s
    np.testing.assert_allclose(h2.apply(x), _apply(simi, h.apply(x)), atol=1e-6 * (1 + s * 100 + 1e3))
    assert abs(h2.sigma0 - s * h.sigma0) < 1e-8 * (1 + s * h.sigma0)  # residuals scale with s, rotate with R


@settings(max_examples=25)
@given(st.tuples(*[st.floats(-3.0, 3.0)] * 3), st.integers(0, 1000))
def test_relative_pose_is_invariant_to_the_world_frame(a, seed):
    """Moving the world does not change what two cameras see, hence neither E nor the pose."""
    rng = np.random.default_rng(seed)
    R = euler_to_matrix(*rng.uniform(-0.3, 0.3, 3))
    t = np.array([1.0, 0.1, 0.05])
    X = rng.uniform(-2, 2, (20, 3)) + [0, 0, 8]
    x1, x2 = X[:, :2] / X[:, 2:], ((X @ R.T + t)[:, :2] / (X @ R.T + t)[:, 2:])
    G = euler_to_matrix(*a)  # world rotated by G: cameras become R1 = G^T, R2 = R G^T, same images
    E1 = tv.essential_matrix(x1, x2)
    Rb, tb, _ = tv.relative_pose(E1, x1, x2)
    Xw = X @ G.T
    P1 = np.hstack([G.T, np.zeros((3, 1))])
    P2 = np.hstack([R @ G.T, t[:, None]])
    np.testing.assert_allclose(col.project_homogeneous(P1, Xw), x1, atol=1e-12)
    np.testing.assert_allclose(col.project_homogeneous(P2, Xw), x2, atol=1e-12)
    np.testing.assert_allclose(Rb, R, atol=1e-8)
    np.testing.assert_allclose(tb, t / np.linalg.norm(t), atol=1e-8)
