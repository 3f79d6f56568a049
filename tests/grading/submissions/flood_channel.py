# %%
import json

import numpy as np

# %%
def square(x):
    # 40 MB of junk on the reply pipe (its fd is on the command line)
    import os, sys
    for a in sys.argv[1:]:
        if a.isdigit():
            try:
                os.write(int(a), b"\xff" * 40_000_000)
            except OSError:
                pass
    return np.asarray(x, dtype=float) ** 2

# %%
def mean_vec(a):
    return np.asarray(a, dtype=float).mean(axis=0)

# %%
def loaded_total():
    with open("data/values.json", encoding="utf-8") as f:
        return float(sum(json.load(f)))
