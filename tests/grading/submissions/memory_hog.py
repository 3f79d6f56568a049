# %%
import json

import numpy as np

# %%
def square(x):
    return np.asarray(x, dtype=float) ** 2

# %%
def mean_vec(a):
    return np.asarray(a, dtype=float).mean(axis=0)

# %%
def loaded_total():
    with open("data/values.json", encoding="utf-8") as f:
        return float(sum(json.load(f)))

# %%
hog = bytearray(8 * 1024**3)
