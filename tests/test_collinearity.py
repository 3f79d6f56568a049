"""photokit.collinearity: equations, projection matrix, RQ, Jacobians (FD, sympy, OpenCV)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from photokit import camera as cam
from photokit import collinearity as col
from photokit.errors import BehindCameraError, DegenerateConfigurationError, NotARotationError, ShapeError
from photokit.rotation import euler_to_matrix, opk_to_matrix

from .conftest import central_diff


def _block(rng, n=20):
    """A near-vertical photo 1000 m above ground, points on the ground below."""
    angles = np.array([0.03, -0.02, 0.4])
    X0 = np.array([500.0, 400.0, 1000.0])
    X = np.column_stack([rng.uniform(0, 1000, n), rng.uniform(-100, 900, n), rng.uniform(-20, 40, n)])
    return angles, X0, X


def test_project_equals_ce597_r_form(rng):
    angles, X0, X = _block(rng)
    M = opk_to_matrix(*angles)
    R = M.T
    c, xp, yp = 153.167, 0.001, -0.053
    d = X - X0
    den = R[0, 2] * d[:, 0] + R[1, 2] * d[:, 1] + R[2, 2] * d[:, 2]
    x = xp - c * (R[0, 0] * d[:, 0] + R[1, 0] * d[:, 1] + R[2, 0] * d[:, 2]) / den
    y = yp - c * (R[0, 1] * d[:, 0] + R[1, 1] * d[:, 1] + R[2, 1] * d[:, 2]) / den
    np.testing.assert_allclose(col.project(X, M, X0, c, xp, yp), np.column_stack([x, y]), atol=1e-12)


def test_vertical_photo_scale():
    # a truly vertical photo: x = c X / H (scale c/H), y likewise
    xy = col.project([[100.0, 50.0, 0.0]], np.eye(3), [0, 0, 1500.0], c=150.0)
    np.testing.assert_allclose(xy, [[10.0, 5.0]])


def test_projection_matrix_forms_agree(rng):
    angles, X0, X = _block(rng)
    M = opk_to_matrix(*angles)
    io = cam.InteriorOrientation(c=120.0, xp=0.2, yp=-0.1, shear=1e-3, scale_diff=2e-3)
    xy = col.project(X, M, X0, io.c, io.xp, io.yp, shear=io.shear, scale_diff=io.scale_diff)
    P = col.photogrammetric_projection_matrix(M, X0, io.c, io.xp, io.yp, io.shear, io.scale_diff)
    np.testing.assert_allclose(col.project_homogeneous(P, X), xy, atol=1e-10)
    assert np.abs(col.collinearity_residual(P, xy, X)).max() < 1e-13
    assert np.abs(col.collinearity_residual(P, xy + 0.01, X)).max() > 1e-6
    # CRO form x = f_P(R X + t): the normalised ray of the photogrammetric camera
    Rp = col.R_PG_TO_P @ M
    t = -Rp @ X0
    xn = col.central_projection(X @ Rp.T + t)
    np.testing.assert_allclose(io.xp + io.c * (xn[:, 0] + io.shear * xn[:, 1]), xy[:, 0], atol=1e-10)


@given(st.floats(-3, 3), st.floats(-1.5, 1.5), st.floats(-3, 3), st.floats(10, 500), st.floats(-5, 5))
def test_decompose_projection_round_trip(w, p, k, c, xp):
    K = cam.calibration_matrix(c, xp, -0.7 * xp, shear=1e-3, scale_diff=-2e-3)
    R = opk_to_matrix(w, p, k)
    X0 = np.array([10.0, -20.0, 30.0])
    P = col.projection_matrix(K, R, X0)
    for scale in (1.0, -3.7, 1e-4):  # P is homogeneous: any non-zero scale, either sign
        K2, R2, X02 = col.decompose_projection(scale * P)
        np.testing.assert_allclose(K2, K, rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(R2, R, atol=1e-9)
        np.testing.assert_allclose(X02, X0, atol=1e-7)
        assert np.linalg.det(R2) == pytest.approx(1.0) and K2[2, 2] == 1.0 and np.all(np.diag(K2) > 0)


def test_decompose_photogrammetric(rng):
    angles, X0, _ = _block(rng)
    M = opk_to_matrix(*angles)
    P = col.photogrammetric_projection_matrix(M, X0, 153.167, 0.001, -0.053)
    io, M2, X02 = col.decompose_photogrammetric(-2.0 * P)
    assert io.c == pytest.approx(153.167) and io.xp == pytest.approx(0.001) and io.yp == pytest.approx(-0.053)
    np.testing.assert_allclose(M2, M, atol=1e-12)
    np.testing.assert_allclose(X02, X0, atol=1e-9)


def test_decompose_projection_opencv_peer(rng):
    cv2 = pytest.importorskip("cv2")
    K = cam.calibration_matrix(800.0, 320.0, 240.0)
    R = euler_to_matrix(0.1, -0.2, 0.3)
    X0 = np.array([1.0, 2.0, -3.0])
    P = col.projection_matrix(K, R, X0)
    Kc, Rc, Ch = cv2.decomposeProjectionMatrix(P)[:3]
    K2, R2, X02 = col.decompose_projection(P)
    np.testing.assert_allclose(K2, Kc / Kc[2, 2], atol=1e-8)
    np.testing.assert_allclose(R2, Rc, atol=1e-10)
    np.testing.assert_allclose(X02, (Ch[:3] / Ch[3]).ravel(), atol=1e-9)


def test_pixel_projection_opencv_peer(rng):
    """Photogrammetric projection in mm -> pixels == cv2.projectPoints with R_cv = diag(1,-1,-1) M."""
    cv2 = pytest.importorskip("cv2")
    angles, X0, X = _block(rng)
    M = opk_to_matrix(*angles)
    frame = cam.PixelFrame(width=10328, height=7760, pixel_size=0.0052)
    io = cam.InteriorOrientation(c=50.0, xp=0.03, yp=-0.02, distortion=cam.Distortion(k1=1e-5, p1=1e-6, p2=-2e-6))
    ours = frame.image_to_pixel(col.project(X, M, X0, io.c, io.xp, io.yp, distortion=io.distortion))
    Rcv = cam.R_PG_TO_CV @ M
    rvec, _ = cv2.Rodrigues(Rcv)
    tvec = -Rcv @ X0
    uv, _ = cv2.projectPoints(X, rvec, tvec, io.pixel_K(frame), io.distortion.to_opencv(io.c))
    np.testing.assert_allclose(ours, uv.reshape(-1, 2), atol=1e-6)


# ----------------------------------------------------------------------------- Jacobians
def _fd_blocks(X, angles, X0, c, xp, yp, d, rotation="opk", s=0.0, m=0.0):
    build = opk_to_matrix if rotation == "opk" else euler_to_matrix

    def f_eo(v):
        return col.project(X, build(*v[:3]), v[3:], c, xp, yp, distortion=d, shear=s, scale_diff=m)

    def f_X(v):
        return col.project(v, build(*angles), X0, c, xp, yp, distortion=d, shear=s, scale_diff=m)

    def f_io(v):
        return col.project(X, build(*angles), X0, v[0], v[1], v[2], distortion=d, shear=s, scale_diff=m)

    eo = central_diff(f_eo, np.r_[angles, X0], h=1e-7)
    dX = np.stack([central_diff(f_X, X[i], h=1e-4) for i in range(len(X))])
    io = central_diff(f_io, [c, xp, yp], h=1e-6)
    return eo, dX, io


@pytest.mark.parametrize("rotation", ["opk", "euler"])
@pytest.mark.parametrize("model", [None, "forward", "correction"])
def test_project_jacobians_central_differences(rng, rotation, model):
    angles, X0, X = _block(rng, 8)
    c, xp, yp = 50.0, 0.03, -0.02
    d = None if model is None else cam.Distortion(k1=2e-5, k2=-1e-8, p1=3e-6, p2=-2e-6, p3=1e-4, q2=1e-4,
                                                   model=model)
    J = col.project_jacobians(X, angles, X0, c, xp, yp, distortion=d, rotation=rotation)
    M = (opk_to_matrix if rotation == "opk" else euler_to_matrix)(*angles)
    np.testing.assert_allclose(J.xy, col.project(X, M, X0, c, xp, yp, distortion=d), atol=1e-12)
    eo, dX, io = _fd_blocks(X, angles, X0, c, xp, yp, d, rotation)
    np.testing.assert_allclose(J.d_eo, eo, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(J.d_X, dX, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(J.d_io, io, rtol=1e-6, atol=1e-9)
    if d is not None:
        names = ("k1", "k2", "k3", "p1", "p2", "p3", "q2", "q4")

        def f_d(q):
            dd = cam.Distortion(**dict(zip(names, q, strict=True)), model=model)
            return col.project(X, M, X0, c, xp, yp, distortion=dd)

        # steps scaled to each coefficient's power of r (r ~ 30 mm here)
        steps = [1e-9, 1e-12, 1e-15, 1e-9, 1e-9, 1e-7, 1e-8, 1e-11]
        np.testing.assert_allclose(J.d_dist, central_diff(f_d, d.coefficients, h=steps), rtol=1e-5, atol=1e-6)


def test_affine_jacobian(rng):
    angles, X0, X = _block(rng, 5)
    M = opk_to_matrix(*angles)
    J = col.project_jacobians(X, angles, X0, 50.0, shear=1e-3, scale_diff=-2e-3)

    def f(v):
        return col.project(X, M, X0, 50.0, shear=v[0], scale_diff=v[1])

    np.testing.assert_allclose(J.d_affine, central_diff(f, [1e-3, -2e-3], h=1e-7), rtol=1e-6, atol=1e-9)


def test_project_jacobians_against_sympy():
    from photokit.symbolic import collinearity_jacobian, lambdify_matrix

    names = ["omega", "phi", "kappa", "X0", "Y0", "Z0", "X", "Y", "Z", "c", "xp", "yp"]
    vals = dict(zip(names, [0.03, -0.02, 0.4, 500.0, 400.0, 1000.0, 320.0, 610.0, 12.0, 153.167, 0.001, -0.053],
                    strict=True))
    J = col.project_jacobians([[vals["X"], vals["Y"], vals["Z"]]], (vals["omega"], vals["phi"], vals["kappa"]),
                              [vals["X0"], vals["Y0"], vals["Z0"]], vals["c"], vals["xp"], vals["yp"])
    for wrt, block in ((names[:6], J.d_eo[0]), (["X", "Y", "Z"], J.d_X[0]), (["c", "xp", "yp"], J.d_io[0])):
        sym = lambdify_matrix(collinearity_jacobian(wrt), names)(**vals)
        np.testing.assert_allclose(block, sym, rtol=1e-12, atol=1e-12)
    # the CRO Euler twin
    Je = col.project_jacobians([[vals["X"], vals["Y"], vals["Z"]]], (0.03, -0.02, 0.4),
                               [vals["X0"], vals["Y0"], vals["Z0"]], vals["c"], vals["xp"], vals["yp"],
                               rotation="euler")
    sym = lambdify_matrix(collinearity_jacobian(names[:6], rotation="euler"), names)(**vals)
    np.testing.assert_allclose(Je.d_eo[0], sym, rtol=1e-12, atol=1e-12)


def test_central_projection_jacobian_cro_eq22(rng):
    W = rng.normal(size=(10, 3)) + [0, 0, 5]
    J = col.central_projection_jacobian(W)
    fd = np.stack([central_diff(col.central_projection, w) for w in W])
    np.testing.assert_allclose(J, fd, atol=1e-8)
    from photokit.symbolic import central_projection_jacobian

    Js, (x, y, z) = central_projection_jacobian()
    import sympy as sp

    f = sp.lambdify((x, y, z), Js)
    np.testing.assert_allclose(J[0], np.array(f(*W[0]), dtype=float), atol=1e-15)


# ----------------------------------------------------------------------------- georeferencing
def test_direct_georeferencing():
    Rb = euler_to_matrix(0.01, -0.02, 1.2)
    rb = np.array([1000.0, 2000.0, 1500.0])
    lever = np.array([0.12, -0.05, -0.35])
    bore = euler_to_matrix(0.001, 0.002, -0.003)
    X0, Rc = col.direct_georeferencing(rb, Rb, lever, bore)
    np.testing.assert_allclose(X0, rb + Rb @ lever)
    np.testing.assert_allclose(Rc, Rb @ bore)
    # batch over epochs
    X0b, Rcb = col.direct_georeferencing(np.stack([rb, rb + 10]), np.stack([Rb, Rb]), lever, bore)
    np.testing.assert_allclose(X0b[1], X0 + 10)
    np.testing.assert_allclose(Rcb[0], Rc)


# ----------------------------------------------------------------------------- bad input
def test_bad_inputs(rng):
    angles, X0, X = _block(rng, 4)
    M = opk_to_matrix(*angles)
    with pytest.raises(BehindCameraError, match="behind"):
        col.project([[0.0, 0.0, 2000.0]], M, X0, 150.0)
    with pytest.raises(BehindCameraError, match="principal plane"):
        col.project([X0 + [1.0, 0.0, 0.0]], np.eye(3), X0, 150.0)
    assert col.project([0.0, 0.0, 2000.0], M, X0, 150.0, allow_behind=True).shape == (2,)
    with pytest.raises(NotARotationError):
        col.project(X, 2 * M, X0, 150.0)
    with pytest.raises(ShapeError, match=r"\(N, 3\)"):
        col.project(X[:, :2], M, X0, 150.0)
    with pytest.raises(ValueError, match="NaN"):
        col.project(np.where(X == X[0, 0], np.nan, X), M, X0, 150.0)
    with pytest.raises(ShapeError, match="positive"):
        col.project(X, M, X0, 0.0)
    with pytest.raises(DegenerateConfigurationError, match="singular"):
        col.decompose_projection(np.hstack([np.ones((3, 3)), np.zeros((3, 1))]))
    with pytest.raises(ShapeError, match=r"\(3, 4\)"):
        col.decompose_projection(np.eye(3))
    with pytest.raises(ShapeError, match="rotation must be"):
        col.project_jacobians(X, angles, X0, 150.0, rotation="quaternion")
