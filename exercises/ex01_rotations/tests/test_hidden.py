"""Hidden tests of exercise 1 (never shipped)."""

import numpy as np
import pytest

from photokit import rotation as rot
from photokit.grading import expect_array, expect_close

RNG_ANGLES = np.array([[2.9, -1.3, -3.0], [-0.7, 1.4, 2.2], [0.01, 0.02, -0.03]])


@pytest.mark.question("q1")
@pytest.mark.points(2)
def test_build_M_large_angles_hidden(sub):
    for a in RNG_ANGLES:
        M = expect_array(sub.build_M(*a), shape=(3, 3), finite=True, name=f"build_M{tuple(a)}")
        expect_close(M, rot.opk_to_matrix(*a), name=f"build_M{tuple(a)}")


@pytest.mark.question("q2")
@pytest.mark.points(1)
def test_orthogonality_order_hidden(sub):
    A = np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 2.0], [0.0, 0.0, 1.0]])
    r = expect_array(sub.orthogonality_residuals(A), shape=(6,), name="orthogonality_residuals(A)")
    expect_close(r, [0.0, 1.0, 4.0, 1.0, 0.0, 2.0], name="orthogonality_residuals(A)")


@pytest.mark.question("q3")
@pytest.mark.points(2)
def test_extract_all_quadrants_hidden(sub):
    for a in RNG_ANGLES:
        got = expect_array(sub.extract_opk(rot.opk_to_matrix(*a)), shape=(3,), finite=True, name="extract_opk(M)")
        expect_close(got, a, atol=1e-9, name=f"extract_opk(M{tuple(a)})")


@pytest.mark.question("q4")
@pytest.mark.points(1)
def test_dM_dkappa_is_minus_skew_e3_M_hidden(sub):
    a = np.array([2.0, -1.0, 0.7])
    expect_close(sub.dM_dkappa(*a), -rot.skew([0, 0, 1]) @ rot.opk_to_matrix(*a), atol=1e-12,
                 name="dM_dkappa(2.0, -1.0, 0.7)")


@pytest.mark.question("q5")
@pytest.mark.points(1)
def test_rodrigues_unnormalised_axis_hidden(sub):
    R = expect_array(sub.rodrigues(2.5, [3.0, -4.0, 12.0]), shape=(3, 3), finite=True, name="rodrigues(2.5, ...)")
    expect_close(R, rot.rodrigues(2.5, [3.0, -4.0, 12.0]), name="rodrigues(2.5, [3, -4, 12])")
