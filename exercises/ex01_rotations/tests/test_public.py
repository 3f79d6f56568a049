"""Public tests of exercise 1 (shipped with the notebook; check("qN") runs them)."""

import numpy as np
import pytest

from photokit import rotation as rot
from photokit.grading import expect_array, expect_close


@pytest.mark.question("q1")
@pytest.mark.points(1)
def test_build_M_identity(sub):
    """zero angles give the identity"""
    M = expect_array(sub.build_M(0.0, 0.0, 0.0), shape=(3, 3), dtype=float, finite=True, name="build_M(0, 0, 0)")
    expect_close(M, np.eye(3), name="build_M(0, 0, 0)")


@pytest.mark.question("q1")
@pytest.mark.points(2)
def test_build_M_table(sub):
    """agrees with the m11..m33 table of the slides"""
    M = expect_array(sub.build_M(0.1, 0.2, 0.3), shape=(3, 3), finite=True, name="build_M(0.1, 0.2, 0.3)")
    want = rot.opk_to_matrix(0.1, 0.2, 0.3)
    expect_close(M, want, name="build_M(0.1, 0.2, 0.3)", hints=[
        (want.T, "your matrix is the transpose of M: check the order M = M_kappa M_phi M_omega and the signs of "
                 "the sines (M rotates object axes into image axes)"),
        (rot.opk_to_matrix(*np.deg2rad([0.1, 0.2, 0.3])), "the angles arrive in radians: do not convert them "
                                                            "with np.deg2rad or np.radians"),
        (rot.opk_to_matrix(0.3, 0.2, 0.1), "omega and kappa are swapped: the arguments are (omega, phi, kappa)"),
    ])


@pytest.mark.question("q2")
@pytest.mark.points(1)
def test_orthogonality_of_a_rotation(sub):
    r = expect_array(sub.orthogonality_residuals(rot.opk_to_matrix(0.5, -0.3, 1.0)), shape=(6,), finite=True,
                     name="orthogonality_residuals(M)")
    expect_close(r, np.zeros(6), atol=1e-12, name="orthogonality_residuals(M)")


@pytest.mark.question("q2")
@pytest.mark.points(1)
def test_orthogonality_of_a_scaled_matrix(sub):
    r = expect_array(sub.orthogonality_residuals(2.0 * np.eye(3)), shape=(6,), name="orthogonality_residuals(2 I)")
    expect_close(r, [3.0, 3.0, 3.0, 0.0, 0.0, 0.0], name="orthogonality_residuals(2 I)")


@pytest.mark.question("q3")
@pytest.mark.points(2)
def test_extract_small_angles(sub):
    a = expect_array(sub.extract_opk(rot.opk_to_matrix(0.1, -0.2, 0.3)), shape=(3,), finite=True,
                     name="extract_opk(M)")
    expect_close(a, [0.1, -0.2, 0.3], name="extract_opk(M)")


@pytest.mark.question("q4")
@pytest.mark.points(2)
def test_dM_dkappa_central_differences(sub):
    a = np.array([0.2, 0.1, -0.5])
    h = 1e-6
    fd = (rot.opk_to_matrix(*(a + [0, 0, h])) - rot.opk_to_matrix(*(a - [0, 0, h]))) / (2 * h)
    d = expect_array(sub.dM_dkappa(*a), shape=(3, 3), finite=True, name="dM_dkappa(0.2, 0.1, -0.5)")
    expect_close(d, fd, atol=1e-8, name="dM_dkappa(0.2, 0.1, -0.5)")


@pytest.mark.question("q5")
@pytest.mark.points(1)
def test_rodrigues_about_z(sub):
    R = expect_array(sub.rodrigues(np.pi / 2, [0.0, 0.0, 1.0]), shape=(3, 3), finite=True,
                     name="rodrigues(pi/2, e3)")
    expect_close(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12, name="rodrigues(pi/2, e3) @ e1")
