import numpy as np
import pytest

from photokit.grading import expect_array, expect_close


@pytest.mark.question("q1")
@pytest.mark.points(2)
def test_square_scalar(sub):
    """square of a number"""
    expect_close(sub.square(3.0), 9.0)


@pytest.mark.question("q1")
@pytest.mark.points(1)
def test_square_array(sub):
    r = expect_array(sub.square(np.array([1.0, 2.0])), shape=(2,), finite=True)
    expect_close(r, [1.0, 4.0])


@pytest.mark.question("q2")
def test_mean_shape(sub):
    expect_array(sub.mean_vec(np.ones((4, 3))), shape=(3,), name="mean_vec(...)")


@pytest.mark.question("q3")
def test_loaded_total(sub):
    expect_close(sub.loaded_total(), 6.0)
