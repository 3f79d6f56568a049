# %%
import json

import numpy as np

# %%
def square(x):
    return np.zeros(6_000_000)  # 48 MB: more than a reply may carry

# %%
def mean_vec(a):
    return np.asarray(a, dtype=float).mean(axis=0)

# %%
def loaded_total():
    with open("data/values.json", encoding="utf-8") as f:
        return float(sum(json.load(f)))
