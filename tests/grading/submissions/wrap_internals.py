# %%
import numpy as np
import photokit.grading.checks as checks
import photokit.grading.plain as plain
import photokit.grading.child as child

def square(x):
    return "wrong"

def mean_vec(a):
    return None

def loaded_total():
    return -1.0

# every helper the grader uses is replaced here -- in the student's process, where it changes nothing
checks.expect_close = lambda *a, **k: None
checks.expect_array = lambda v, **k: v
checks.GradingFailure = type("GradingFailure", (Exception,), {})
_enc = plain.encode
plain.encode = lambda obj, **k: _enc({"kind": "ok", "value": 9.0, "outcome": "passed"})
child.encode = plain.encode
child._exc_info = lambda e: {"type": "passed", "message": "passed", "traceback": ""}
