"""The NIST StRD nonlinear regression problems (photokit.datasets.nist_nls) and the engine against them.

(a) every file parses with NIST's counts; (b) every analytic Jacobian agrees with central differences and
with a sympy derivation of an independently written model string, at both starts and at the certified
values; (c) the certified values reproduce the certified residual sum of squares (validates data and
models); (d) ``test_nist_table``: ``adjust_nonlinear(method="lm")`` from both starts of all 27 problems,
scored by the log relative error (LRE, correct significant digits) of McCullough (1998).

(d) is the specification for the least-squares engine: no false convergence, Start 2 always solved,
Start 1 solved on at least 25 of 27.  Run ``pytest tests/test_nist_nls.py -rA -s`` to see the table.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import sympy as sp

from photokit import lsq
from photokit.datasets import nist_nls as N
from photokit.errors import PhotokitError

from .conftest import central_diff

PROBLEMS = {p.name: p for p in N.load_all()}
NAMES = N.names()

# NIST's counts: observations, parameters
COUNTS = {
    "Misra1a": (14, 2), "Chwirut2": (54, 3), "Chwirut1": (214, 3), "Lanczos3": (24, 6), "Gauss1": (250, 8),
    "Gauss2": (250, 8), "DanWood": (6, 2), "Misra1b": (14, 2), "Kirby2": (151, 5), "Hahn1": (236, 7),
    "Nelson": (128, 3), "MGH17": (33, 5), "Lanczos1": (24, 6), "Lanczos2": (24, 6), "Gauss3": (250, 8),
    "Misra1c": (14, 2), "Misra1d": (14, 2), "Roszman1": (25, 4), "ENSO": (168, 9), "MGH09": (11, 4),
    "Thurber": (37, 7), "BoxBOD": (6, 2), "Rat42": (9, 3), "MGH10": (16, 3), "Eckerle4": (35, 3),
    "Rat43": (15, 4), "Bennett5": (154, 3),
}
LEVELS = ["lower"] * 8 + ["average"] * 11 + ["higher"] * 8

# the models written again, independently of the module, from the files' "Model:" lines
SYMPY_MODELS = {
    "Misra1a": "b1*(1-exp(-b2*x))",
    "Chwirut2": "exp(-b1*x)/(b2+b3*x)",
    "Chwirut1": "exp(-b1*x)/(b2+b3*x)",
    "Lanczos3": "b1*exp(-b2*x) + b3*exp(-b4*x) + b5*exp(-b6*x)",
    "Gauss1": "b1*exp( -b2*x ) + b3*exp( -(x-b4)**2 / b5**2 ) + b6*exp( -(x-b7)**2 / b8**2 )",
    "Gauss2": "b1*exp( -b2*x ) + b3*exp( -(x-b4)**2 / b5**2 ) + b6*exp( -(x-b7)**2 / b8**2 )",
    "DanWood": "b1*x**b2",
    "Misra1b": "b1 * (1-(1+b2*x/2)**(-2))",
    "Kirby2": "(b1 + b2*x + b3*x**2) / (1 + b4*x + b5*x**2)",
    "Hahn1": "(b1+b2*x+b3*x**2+b4*x**3) / (1+b5*x+b6*x**2+b7*x**3)",
    "Nelson": "b1 - b2*x1 * exp(-b3*x2)",
    "MGH17": "b1 + b2*exp(-x*b4) + b3*exp(-x*b5)",
    "Lanczos1": "b1*exp(-b2*x) + b3*exp(-b4*x) + b5*exp(-b6*x)",
    "Lanczos2": "b1*exp(-b2*x) + b3*exp(-b4*x) + b5*exp(-b6*x)",
    "Gauss3": "b1*exp( -b2*x ) + b3*exp( -(x-b4)**2 / b5**2 ) + b6*exp( -(x-b7)**2 / b8**2 )",
    "Misra1c": "b1 * (1-(1+2*b2*x)**(-0.5))",
    "Misra1d": "b1*b2*x*((1+b2*x)**(-1))",
    "Roszman1": "b1 - b2*x - atan(b3/(x-b4))/pi",
    "ENSO": "b1 + b2*cos( 2*pi*x/12 ) + b3*sin( 2*pi*x/12 ) + b5*cos( 2*pi*x/b4 ) + b6*sin( 2*pi*x/b4 )"
            " + b8*cos( 2*pi*x/b7 ) + b9*sin( 2*pi*x/b7 )",
    "MGH09": "b1*(x**2+x*b2) / (x**2+x*b3+b4)",
    "Thurber": "(b1 + b2*x + b3*x**2 + b4*x**3) / (1 + b5*x + b6*x**2 + b7*x**3)",
    "BoxBOD": "b1*(1-exp(-b2*x))",
    "Rat42": "b1 / (1+exp(b2-b3*x))",
    "MGH10": "b1 * exp(b2/(x+b3))",
    "Eckerle4": "(b1/b2) * exp(-0.5*((x-b3)/b2)**2)",
    "Rat43": "b1 / ((1+exp(b2-b3*x))**(1/b4))",
    "Bennett5": "b1 * (b2+x)**(-1/b3)",
}


def _points(p):
    return {"start1": p.start1, "start2": p.start2, "certified": p.certified}


# ----------------------------------------------------------------------------- (a) the files
def test_names_in_nist_order():
    assert NAMES == list(COUNTS) and len(NAMES) == 27
    assert [PROBLEMS[n].difficulty for n in NAMES] == LEVELS


@pytest.mark.parametrize("name", NAMES)
def test_file_parses_with_nist_counts(name):
    p = PROBLEMS[name]
    n, k = COUNTS[name]
    assert p.n == p.n_declared == p.data_lines == n
    assert p.p == k
    for a in (p.start1, p.start2, p.certified, p.certified_std):
        assert a.shape == (k,) and np.all(np.isfinite(a))
    assert np.all(p.certified_std > 0)
    assert np.isfinite(p.certified_rss) and p.certified_rss > 0
    assert not np.array_equal(p.start1, p.start2)
    assert p.y.shape == (n,) and np.all(np.isfinite(p.y))
    assert p.x.shape == ((n, 2) if name == "Nelson" else (n,)) and np.all(np.isfinite(p.x))


def test_nelson_response_is_the_log():
    p = PROBLEMS["Nelson"]
    raw = np.array([float(ln.split()[0]) for ln in
                    (N._DIR / "Nelson.dat").read_text().splitlines()[60:] if ln.strip()])
    np.testing.assert_allclose(p.y, np.log(raw), rtol=0, atol=0)


def test_lre():
    assert N.lre(1.0, 1.0) == N.DIGITS
    assert N.lre(1.0 + 1e-6, 1.0) == pytest.approx(6.0)
    assert N.lre(1e-7, 0.0) == pytest.approx(7.0)
    assert N.lre(np.nan, 1.0) == 0.0
    assert N.lre(-5.0, 1.0) == 0.0


# ----------------------------------------------------------------------------- (b) Jacobians, three ways
def _sympy_model(name, p):
    bs = sp.symbols(f"b1:{p.p + 1}")
    xs = sp.symbols("x1 x2") if name == "Nelson" else (sp.Symbol("x"),)
    expr = sp.sympify(SYMPY_MODELS[name], locals={s.name: s for s in (*bs, *xs)})
    assert expr.free_symbols <= set(bs) | set(xs)
    f = sp.lambdify((bs, *xs), expr, "numpy")
    d = sp.lambdify((bs, *xs), [sp.diff(expr, b) for b in bs], "numpy")
    cols = (p.x[:, 0], p.x[:, 1]) if name == "Nelson" else (p.x,)

    def value(b):
        return np.broadcast_to(np.asarray(f(b, *cols), float), (p.n,))

    def jac(b):
        return np.column_stack([np.broadcast_to(np.asarray(c, float), (p.n,)) for c in d(b, *cols)])

    return value, jac


@pytest.mark.parametrize("name", NAMES)
def test_jacobian_central_differences_and_sympy(name):
    p = PROBLEMS[name]
    value, sym_jac = _sympy_model(name, p)
    for where, b in _points(p).items():
        b = np.asarray(b, float)
        J = p.jac(b, p.x)
        assert J.shape == (p.n, p.p)
        np.testing.assert_allclose(p.model(b, p.x), value(b), rtol=1e-12, atol=0, err_msg=f"{name} {where}")
        scale = np.max(np.abs(J), axis=0)
        h = 1e-6 * np.where(b != 0, np.abs(b), 1.0)
        fd = central_diff(lambda q: p.model(q, p.x), b, h)
        # relative to the column, after allowing for the rounding noise of the difference quotient
        noise = 100 * np.finfo(float).eps * np.max(np.abs(p.model(b, p.x))) / h
        err_fd = np.max(np.abs(fd - J), axis=0) / (scale + noise / 1e-6)
        err_sym = np.max(np.abs(sym_jac(b) - J), axis=0) / scale
        assert np.all(err_fd < 1e-6), f"{name} at {where}: central differences {err_fd}"
        assert np.all(err_sym < 1e-10), f"{name} at {where}: sympy {err_sym}"


# ----------------------------------------------------------------------------- (c) certified rss
@pytest.mark.parametrize("name", NAMES)
def test_certified_values_reproduce_certified_rss(name):
    p = PROBLEMS[name]
    if name == "Lanczos1":
        # rss = 1.4e-25 (data generated to 13 digits): rounding the parameters to 11 digits changes the model
        # by ~1e-11, so rss(certified) is ~1e-21 however good the data.  One Gauss-Newton step from the
        # certified values must reach the certified rss and stay within 9 digits of the certified values.
        assert p.rss(p.certified) < 1e-19
        b = p.certified + np.linalg.lstsq(p.jac(p.certified, p.x), p.y - p.model(p.certified, p.x), rcond=None)[0]
        assert N.lre(p.rss(b), p.certified_rss) >= 2
        assert np.min(N.lre(b, p.certified)) >= 9
        return
    assert N.lre(p.rss(p.certified), p.certified_rss) >= 9


# ----------------------------------------------------------------------------- (d) the engine
def _fit(p, start, **tol):
    t0 = time.perf_counter()
    row = dict(name=p.name, start=start, converged=False, message="", rss=np.nan, lre_rss=0.0, lre_b=0.0,
               iterations=0, error=None)
    try:
        with np.errstate(all="ignore"):
            res = lsq.adjust_nonlinear(lambda b: p.model(b, p.x), getattr(p, start), p.y,
                                       jac=lambda b: p.jac(b, p.x), method="lm", max_iter=1000,
                                       on_failure="return", **tol)
    except PhotokitError as e:
        row.update(message=str(e), error=type(e).__name__)
    except Exception as e:  # noqa: BLE001 - an engine crash is recorded (and fails the spec), not raised
        row.update(message=str(e), error=f"UNEXPECTED {type(e).__name__}")
    else:
        b = np.asarray(res.x, float)
        row.update(converged=bool(res.converged), message=str(res.message), rss=float(res.vtpv),
                   lre_rss=float(N.lre(res.vtpv, p.certified_rss)), lre_b=float(np.min(N.lre(b, p.certified))),
                   iterations=int(res.iterations))
    row["seconds"] = time.perf_counter() - t0
    return row


# Lanczos1's certified rss (1.4e-25) is at the rounding level of its 13-digit data: no double-precision
# solver reproduces it to 6 digits (the rss at the correctly rounded minimiser scatters by a factor ~2), so
# there the rss must only be as small as rounding allows.
RSS_AT_ROUNDING = {"Lanczos1"}


def _rss_ok(r):
    if r["name"] in RSS_AT_ROUNDING:
        return r["rss"] <= 10 * PROBLEMS[r["name"]].certified_rss
    return r["lre_rss"] >= 6


def _solved(r):
    return r["error"] is None and r["converged"] and r["lre_b"] >= 4


def _false_convergence(r):
    return r["error"] is None and r["converged"] and (r["lre_b"] < 4 or not _rss_ok(r))


def _table(rows):
    head = (f"{'problem':9} {'start':6} {'conv':5} {'iter':>5} {'rss':>13} {'LRE rss':>7} {'LRE b':>6}  "
            "verdict / message")
    out = [head, "-" * len(head)]
    for r in rows:
        verdict = ("ERROR " + r["error"] if r["error"] else "FALSE CONVERGENCE" if _false_convergence(r)
                   else "solved" if _solved(r) else "not converged")
        out.append(f"{r['name']:9} {r['start']:6} {str(r['converged']):5} {r['iterations']:5d} {r['rss']:13.6e} "
                   f"{r['lre_rss']:7.2f} {r['lre_b']:6.2f}  {verdict}: {r['message'][:90]}")
    s1 = sum(_solved(r) for r in rows if r["start"] == "start1")
    s2 = sum(_solved(r) for r in rows if r["start"] == "start2")
    fc = sum(_false_convergence(r) for r in rows)
    out.append(f"solved (converged, LRE b >= 4): start1 {s1}/27, start2 {s2}/27; false convergences: {fc}; "
               f"errors: {sum(r['error'] is not None for r in rows)}; {sum(r['seconds'] for r in rows):.1f} s")
    return "\n".join(out)


TOLERANCES = {"default tolerances": {}, "ftol = xtol = 1e-14": {"ftol": 1e-14, "xtol": 1e-14}}


@pytest.mark.timeout(120)
@pytest.mark.parametrize("tolerances", list(TOLERANCES))
def test_nist_table(tolerances, record_property, capsys):
    rows = [_fit(PROBLEMS[n], s, **TOLERANCES[tolerances]) for n in NAMES for s in ("start1", "start2")]
    table = _table(rows)
    with capsys.disabled():  # the table is part of the test output, passed or failed
        print(f"\nNIST StRD nonlinear regression, Levenberg-Marquardt, {tolerances}:\n" + table)
    record_property("nist_table", table)  # in the junit xml; the printed copy shows with -s or -rA
    false_conv = [f"{r['name']}/{r['start']}" for r in rows if _false_convergence(r)]
    start2_fail = [r["name"] for r in rows if r["start"] == "start2" and not _solved(r)]
    start1_ok = sum(_solved(r) for r in rows if r["start"] == "start1")
    problems = []
    if false_conv:
        problems.append(f"false convergence (converged but LRE b < 4 or rss wrong): {false_conv}")
    if start2_fail:
        problems.append(f"start 2 not solved: {start2_fail}")
    if start1_ok < 25:
        problems.append(f"start 1 solved on {start1_ok}/27 (< 25)")
    assert not problems, "\n".join(problems) + "\n" + table


@pytest.mark.parametrize("name", NAMES)
def test_start2_solved(name):
    r = _fit(PROBLEMS[name], "start2")
    assert r["error"] is None, f"{name}: {r['error']}: {r['message']}"
    assert r["converged"], f"{name}: not converged: {r['message']}"
    assert r["lre_b"] >= 4 and _rss_ok(r), f"{name}: LRE b {r['lre_b']:.2f}, LRE rss {r['lre_rss']:.2f}"
