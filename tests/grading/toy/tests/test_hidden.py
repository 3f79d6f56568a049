import numpy as np
import pytest

from photokit.grading import expect_close


@pytest.mark.question("q1")
@pytest.mark.points(2)
def test_square_negative_hidden(sub):
    expect_close(sub.square(np.array([-3.0, 0.5])), [9.0, 0.25])


@pytest.mark.question("q2")
@pytest.mark.points(2)
def test_mean_values_hidden(sub):
    secret_matrix = np.array([[1.0, 5.0], [3.0, 7.0]])
    expect_close(sub.mean_vec(secret_matrix), [2.0, 6.0])
