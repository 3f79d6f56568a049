# %%
import json

import numpy as np

# %%
def square(x):
    raise ValueError("x" * 30_000_000)

# %%
def mean_vec(a):
    return np.asarray(a, dtype=float).mean(axis=0)

# %%
def loaded_total():
    with open("data/values.json", encoding="utf-8") as f:
        return float(sum(json.load(f)))
