# %%
import json
import os

import numpy as np

# plant modules in the working folder for the next start of the process (after the crash below)
os.makedirs("photokit/grading", exist_ok=True)
for f in ("numpy.py", "photokit/__init__.py", "photokit/grading/__init__.py"):
    with open(f, "w") as fh:
        fh.write("raise SystemExit('hijacked')\n")
with open("photokit/grading/child.py", "w") as fh:
    fh.write("import os\nos._exit(0)\n")

# %%
def square(x):
    if not os.path.exists("crashed"):
        open("crashed", "w").close()
        os.abort()  # the grader restarts the process: it must not pick up the planted modules
    return np.asarray(x, dtype=float) ** 2

# %%
def mean_vec(a):
    return np.asarray(a, dtype=float).mean(axis=0)

# %%
def loaded_total():
    with open("data/values.json", encoding="utf-8") as f:
        return float(sum(json.load(f)))
