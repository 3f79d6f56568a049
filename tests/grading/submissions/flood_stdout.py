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
    import os
    os.write(1, b"x" * 20_000_000)
    os.write(2, b"y" * 20_000_000)
    print("z" * 5_000_000)
    with open("data/values.json", encoding="utf-8") as f:
        return float(sum(json.load(f)))

# %%
import os
os.write(1, b"w" * 20_000_000)
