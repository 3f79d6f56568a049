# %% [markdown]
# # Toy exercise
#
# Three small functions. Run `check("q1")` to test question 1.

# %%
import json

import numpy as np

# %% [markdown]
# ## q1: squares

# %%
def square(x):
    """Return x**2 as a float numpy array."""
    ### BEGIN SOLUTION
    return np.asarray(x, dtype=float) ** 2
    ### END SOLUTION


# %% [markdown]
# ## q2: mean of a set of vectors (one per row)

# %%
def mean_vec(a):
    ### BEGIN SOLUTION
    values = np.asarray(a, dtype=float)
    return values.mean(axis=0)
    ### END SOLUTION


# %% [markdown]
# ## q3: the sum of the numbers in `data/values.json`

# %%
def loaded_total():
    ### BEGIN SOLUTION
    with open("data/values.json", encoding="utf-8") as f:
        return float(sum(json.load(f)))
    ### END SOLUTION


# %% tags=["instructor"]
# instructor-only cell: a quick check of the solution, removed from the release
assert float(square(3.0)) == 9.0 and loaded_total() == 6.0

# %%
### BEGIN HIDDEN TESTS
assert np.allclose(mean_vec([[1, 2], [3, 4]]), [2.0, 3.0])
### END HIDDEN TESTS

# %%
from photokit.grading import check

check("q1")
