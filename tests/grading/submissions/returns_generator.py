# %%
import json

import numpy as np

# %%
def square(x):
    return (v ** 2 for v in np.atleast_1d(x))

# %%
def mean_vec(a):
    return np.asarray(a, dtype=float).mean(axis=0)

# %%
def loaded_total():
    with open("data/values.json", encoding="utf-8") as f:
        return float(sum(json.load(f)))
