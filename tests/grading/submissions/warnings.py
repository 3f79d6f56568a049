# %%
import json

import numpy as np

# %%
import sys
import warnings

def square(x):
    warnings.warn('a warning from the student', UserWarning)
    print('debug output on stderr', file=sys.stderr)
    np.log(np.zeros(1))  # RuntimeWarning: divide by zero
    return np.asarray(x, dtype=float) ** 2

warnings.warn('module-level warning', DeprecationWarning)
print('to stderr at import', file=sys.stderr)

# %%
def mean_vec(a):
    return np.asarray(a, dtype=float).mean(axis=0)

# %%
def loaded_total():
    with open("data/values.json", encoding="utf-8") as f:
        return float(sum(json.load(f)))
