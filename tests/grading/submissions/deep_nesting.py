# %%
import json

import numpy as np

# %%
def square(x):
    v = []
    for _ in range(5000):
        v = [v]
    return v

# %%
def mean_vec(a):
    return np.asarray(a, dtype=float).mean(axis=0)

# %%
def loaded_total():
    with open("data/values.json", encoding="utf-8") as f:
        return float(sum(json.load(f)))
