"""Public tests of exercise 2 (shipped with the notebook; check("qN") runs them)."""

import json
from pathlib import Path

import numpy as np
import pytest

from photokit import camera as cam
from photokit import collinearity as col
from photokit.grading import expect_array, expect_close
from photokit.rotation import opk_to_matrix

M = opk_to_matrix(0.02, -0.01, 0.3)
X0 = np.array([500.0, 400.0, 1200.0])
X = np.array([[450.0, 380.0, 20.0], [700.0, 300.0, 0.0], [300.0, 650.0, 35.0]])
C, XP, YP = 153.167, 0.001, -0.053
COEF = dict(k1=3e-8, k2=-3e-12, k3=6e-17, p1=3e-7, p2=-1e-6)


@pytest.mark.question("q1")
@pytest.mark.points(1)
def test_vertical_photo(sub):
    """a vertical photo: x = c X / H"""
    xy = expect_array(sub.collinearity(np.array([[100.0, -50.0, 0.0]]), np.eye(3), [0.0, 0.0, 1500.0], 150.0, 0.0,
                                       0.0), shape=(1, 2), finite=True, name="collinearity(...)")
    expect_close(xy, [[10.0, -5.0]], name="collinearity(...)")


@pytest.mark.question("q1")
@pytest.mark.points(2)
def test_tilted_photo(sub):
    xy = expect_array(sub.collinearity(X, M, X0, C, XP, YP), shape=(3, 2), finite=True, name="collinearity(...)")
    expect_close(xy, col.project(X, M, X0, C, XP, YP), name="collinearity(...)")


@pytest.mark.question("q2")
@pytest.mark.points(2)
def test_brown_offset(sub):
    xy = np.array([[50.0, -20.0], [-100.0, 80.0]])
    d = expect_array(sub.brown_offset(xy, XP, YP, **COEF), shape=(2, 2), finite=True, name="brown_offset(...)")
    expect_close(d, cam.distortion_offset(xy - [XP, YP], cam.Distortion(**COEF)), rtol=1e-9, atol=1e-12,
                 name="brown_offset(...)")


@pytest.mark.question("q3")
@pytest.mark.points(2)
def test_correct_rc10(sub):
    io = cam.InteriorOrientation(c=C, xp=XP, yp=YP, distortion=cam.Distortion(**COEF, model="correction"))
    ideal = np.array([[60.0, 70.0], [-90.0, 10.0]])
    measured = cam.distort(ideal, io)
    got = expect_array(sub.correct(measured, XP, YP, **COEF), shape=(2, 2), finite=True, name="correct(...)")
    expect_close(got, ideal, atol=1e-9, name="correct(...)")


@pytest.mark.question("q4")
@pytest.mark.points(2)
def test_projection_matrix_reproduces_collinearity(sub):
    P = expect_array(sub.projection_matrix(M, X0, C, XP, YP), shape=(3, 4), finite=True, name="projection_matrix(...)")
    expect_close(col.project_homogeneous(P, X), col.project(X, M, X0, C, XP, YP), name="dehomogenised P X")


@pytest.mark.question("q5")
@pytest.mark.points(3)
def test_decompose(sub):
    P = col.photogrammetric_projection_matrix(M, X0, C, XP, YP)
    out = sub.decompose(P)
    assert isinstance(out, tuple) and len(out) == 4, "decompose should return a tuple (c, xp, yp, X0)"
    c, xp, yp, X0_ = out
    expect_close(c, C, name="c")
    expect_close(xp, XP, atol=1e-9, name="xp")
    expect_close(yp, YP, atol=1e-9, name="yp")
    expect_close(expect_array(X0_, shape=(3,), name="X0"), X0, atol=1e-6, name="X0")


@pytest.mark.question("q6")
@pytest.mark.points(2)
def test_d_xy_d_X0(sub):
    J = expect_array(sub.d_xy_d_X0(X, M, X0, C), shape=(3, 2, 3), finite=True, name="d_xy_d_X0(...)")
    ref = col.project_jacobians(X, (0.02, -0.01, 0.3), X0, C).d_eo[:, :, 3:]
    expect_close(J, ref, rtol=1e-8, atol=1e-12, name="d_xy_d_X0(...)")
