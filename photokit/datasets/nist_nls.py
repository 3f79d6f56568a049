"""The 27 NIST StRD nonlinear least-squares problems: data, starts, certified values, models, Jacobians.

The ``.dat`` files in ``nist_nls/`` hold NIST's Statistical Reference Datasets for nonlinear regression
(NIST Information Technology Laboratory, public domain; see ``nist_nls/SOURCE.md`` for where each file
came from and which ones are reconstructions in the NIST layout rather than verbatim copies).  Each
problem is ``y = f(b, x) + e`` with two published starting points ("Start 1" far, "Start 2" near) and
certified parameters, standard deviations and residual sum of squares (11 significant digits).

Nelson is fitted as NIST states it, ``log(y) = b1 - b2*x1*exp(-b3*x2)``: :func:`load` returns the
log of the response, so every problem is ``y ~ model(b, x)`` without a special case.

Accuracy is reported as the log relative error of McCullough (1998), :func:`lre`: the number of
correct significant digits of an estimate against the certified value.

>>> p = load("Misra1a")
>>> p.difficulty, p.x.shape, p.start1, p.certified_rss
('lower', (14,), array([5.e+02, 1.e-04]), 0.12455138894)
>>> v = p.y - p.model(p.certified, p.x)
>>> round(float(lre(v @ v, p.certified_rss)), 1) >= 9
True
>>> float(lre(1.0000001, 1.0))
7.0
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["NISTProblem", "names", "load", "load_all", "lre", "DIGITS"]

_DIR = Path(__file__).resolve().parent / "nist_nls"

#: significant digits of NIST's certified values (the cap of :func:`lre`)
DIGITS = 11

_NAMES = (
    # lower difficulty
    "Misra1a", "Chwirut2", "Chwirut1", "Lanczos3", "Gauss1", "Gauss2", "DanWood", "Misra1b",
    # average difficulty
    "Kirby2", "Hahn1", "Nelson", "MGH17", "Lanczos1", "Lanczos2", "Gauss3", "Misra1c", "Misra1d",
    "Roszman1", "ENSO",
    # higher difficulty
    "MGH09", "Thurber", "BoxBOD", "Rat42", "MGH10", "Eckerle4", "Rat43", "Bennett5",
)


@dataclass(frozen=True, eq=False)
class NISTProblem:
    """One NIST StRD nonlinear regression problem, ``y = model(b, x) + e``.

    Attributes
    ----------
    name : NIST's name, e.g. ``"Misra1a"``
    difficulty : ``"lower"``, ``"average"`` or ``"higher"`` (NIST's level of difficulty)
    x : (n,) predictor, or (n, k) for k > 1 predictors (Nelson: columns x1, x2)
    y : (n,) response, already transformed as the model states it (Nelson: ``log`` of the data)
    start1, start2 : (p,) NIST's first (far) and second (near) starting values
    certified : (p,) certified parameter values
    certified_std : (p,) certified standard deviations of the parameters
    certified_rss : certified residual sum of squares (of ``y - model``, Nelson in the log)
    model : ``model(b, x) -> (n,)``
    jac : ``jac(b, x) -> (n, p)``, the analytic ``d model / d b``
    expression : the model as a ``sympy.sympify``-able string in ``b1..bp`` and ``x`` (``x1, x2``)
    n_declared : the number of observations the file's header states
    data_lines : the number of data rows the header's ``Data (lines a to b)`` span states
    """

    name: str
    difficulty: str
    x: np.ndarray
    y: np.ndarray
    start1: np.ndarray
    start2: np.ndarray
    certified: np.ndarray
    certified_std: np.ndarray
    certified_rss: float
    model: Callable
    jac: Callable
    expression: str
    n_declared: int
    data_lines: int

    @property
    def n(self) -> int:
        return len(self.y)

    @property
    def p(self) -> int:
        return len(self.certified)

    def rss(self, b) -> float:
        """Residual sum of squares ``sum (y - model(b, x))^2``."""
        v = self.y - self.model(np.asarray(b, float), self.x)
        return float(v @ v)


def names() -> list[str]:
    """The 27 problem names in NIST's order (lower, then average, then higher difficulty)."""
    return list(_NAMES)


def lre(estimate, certified, digits: float = DIGITS):
    """Log relative error (McCullough 1998): the number of correct significant digits.

    ``-log10(|est - cert| / |cert|)``, or ``-log10|est - cert|`` where ``cert == 0``; capped at
    ``digits`` (the 11 digits of NIST's certified values; an exact match gives the cap) and floored
    at 0 (a NaN or infinite estimate gives 0).  Elementwise for arrays.

    >>> lre([1.001, 2.0, 0.0], [1.0, 2.0, 1e-5]).tolist()
    [3.0, 11.0, 0.0]
    """
    est = np.asarray(estimate, float)
    cert = np.asarray(certified, float)
    err = np.abs(est - cert)
    scale = np.where(cert == 0, 1.0, np.abs(cert))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = -np.log10(err / scale)
    out = np.where(np.isfinite(est), out, 0.0)
    out = np.clip(np.nan_to_num(out, nan=0.0, posinf=digits), 0.0, digits)
    return float(out) if out.ndim == 0 else out


# ----------------------------------------------------------------------------- models
# Each entry: (expression for sympy, model(b, x), jac(b, x)); b is 0-based here, b1 = b[0].

def _exp_sat(b, x):  # Misra1a, BoxBOD: b1*(1-exp(-b2*x))
    e = np.exp(-b[1] * x)
    return b[0] * (1 - e)


def _exp_sat_j(b, x):
    e = np.exp(-b[1] * x)
    return np.column_stack([1 - e, b[0] * x * e])


def _chwirut(b, x):
    return np.exp(-b[0] * x) / (b[1] + b[2] * x)


def _chwirut_j(b, x):
    e, d = np.exp(-b[0] * x), b[1] + b[2] * x
    return np.column_stack([-x * e / d, -e / d**2, -x * e / d**2])


def _lanczos(b, x):
    return b[0] * np.exp(-b[1] * x) + b[2] * np.exp(-b[3] * x) + b[4] * np.exp(-b[5] * x)


def _lanczos_j(b, x):
    e1, e2, e3 = np.exp(-b[1] * x), np.exp(-b[3] * x), np.exp(-b[5] * x)
    return np.column_stack([e1, -b[0] * x * e1, e2, -b[2] * x * e2, e3, -b[4] * x * e3])


def _gauss(b, x):
    return (b[0] * np.exp(-b[1] * x) + b[2] * np.exp(-((x - b[3]) ** 2) / b[4] ** 2)
            + b[5] * np.exp(-((x - b[6]) ** 2) / b[7] ** 2))


def _gauss_j(b, x):
    e = np.exp(-b[1] * x)
    d1, d2 = x - b[3], x - b[6]
    g1, g2 = np.exp(-(d1**2) / b[4] ** 2), np.exp(-(d2**2) / b[7] ** 2)
    return np.column_stack([e, -b[0] * x * e,
                            g1, 2 * b[2] * g1 * d1 / b[4] ** 2, 2 * b[2] * g1 * d1**2 / b[4] ** 3,
                            g2, 2 * b[5] * g2 * d2 / b[7] ** 2, 2 * b[5] * g2 * d2**2 / b[7] ** 3])


def _danwood(b, x):
    return b[0] * x ** b[1]


def _danwood_j(b, x):
    w = x ** b[1]
    return np.column_stack([w, b[0] * w * np.log(x)])


def _misra1b(b, x):
    return b[0] * (1 - (1 + b[1] * x / 2) ** -2)


def _misra1b_j(b, x):
    u = 1 + b[1] * x / 2
    return np.column_stack([1 - u**-2, b[0] * x * u**-3])


def _rational(nnum):
    """``(b1 + b2 x + ... ) / (1 + b_{nnum+1} x + ...)`` with ``nnum`` numerator coefficients."""

    def f(b, x):
        num = sum(b[k] * x**k for k in range(nnum))
        den = 1 + sum(b[nnum + k] * x ** (k + 1) for k in range(len(b) - nnum))
        return num / den

    def j(b, x):
        num = sum(b[k] * x**k for k in range(nnum))
        den = 1 + sum(b[nnum + k] * x ** (k + 1) for k in range(len(b) - nnum))
        cols = [x**k / den for k in range(nnum)]
        cols += [-num * x ** (k + 1) / den**2 for k in range(len(b) - nnum)]
        return np.column_stack(cols)

    return f, j


_kirby, _kirby_j = _rational(3)
_hahn, _hahn_j = _rational(4)


def _nelson(b, x):
    return b[0] - b[1] * x[:, 0] * np.exp(-b[2] * x[:, 1])


def _nelson_j(b, x):
    x1, x2 = x[:, 0], x[:, 1]
    e = np.exp(-b[2] * x2)
    return np.column_stack([np.ones_like(x1), -x1 * e, b[1] * x1 * x2 * e])


def _mgh17(b, x):
    return b[0] + b[1] * np.exp(-x * b[3]) + b[2] * np.exp(-x * b[4])


def _mgh17_j(b, x):
    e4, e5 = np.exp(-x * b[3]), np.exp(-x * b[4])
    return np.column_stack([np.ones_like(x), e4, e5, -x * b[1] * e4, -x * b[2] * e5])


def _misra1c(b, x):
    return b[0] * (1 - (1 + 2 * b[1] * x) ** -0.5)


def _misra1c_j(b, x):
    u = 1 + 2 * b[1] * x
    return np.column_stack([1 - u**-0.5, b[0] * x * u**-1.5])


def _misra1d(b, x):
    return b[0] * b[1] * x / (1 + b[1] * x)


def _misra1d_j(b, x):
    u = 1 + b[1] * x
    return np.column_stack([b[1] * x / u, b[0] * x / u**2])


def _roszman(b, x):
    return b[0] - b[1] * x - np.arctan(b[2] / (x - b[3])) / np.pi


def _roszman_j(b, x):
    d = x - b[3]
    q = np.pi * (d**2 + b[2] ** 2)
    return np.column_stack([np.ones_like(x), -x, -d / q, -b[2] / q])


def _enso(b, x):
    w = 2 * np.pi * x
    return (b[0] + b[1] * np.cos(w / 12) + b[2] * np.sin(w / 12) + b[4] * np.cos(w / b[3])
            + b[5] * np.sin(w / b[3]) + b[7] * np.cos(w / b[6]) + b[8] * np.sin(w / b[6]))


def _enso_j(b, x):
    w = 2 * np.pi * x
    c4, s4, c7, s7 = np.cos(w / b[3]), np.sin(w / b[3]), np.cos(w / b[6]), np.sin(w / b[6])
    return np.column_stack([np.ones_like(x), np.cos(w / 12), np.sin(w / 12),
                            w / b[3] ** 2 * (b[4] * s4 - b[5] * c4), c4, s4,
                            w / b[6] ** 2 * (b[7] * s7 - b[8] * c7), c7, s7])


def _mgh09(b, x):
    return b[0] * (x**2 + x * b[1]) / (x**2 + x * b[2] + b[3])


def _mgh09_j(b, x):
    num, den = x**2 + x * b[1], x**2 + x * b[2] + b[3]
    return np.column_stack([num / den, b[0] * x / den, -b[0] * num * x / den**2, -b[0] * num / den**2])


def _rat42(b, x):
    return b[0] / (1 + np.exp(b[1] - b[2] * x))


def _rat42_j(b, x):
    e = np.exp(b[1] - b[2] * x)
    return np.column_stack([1 / (1 + e), -b[0] * e / (1 + e) ** 2, b[0] * x * e / (1 + e) ** 2])


def _mgh10(b, x):
    return b[0] * np.exp(b[1] / (x + b[2]))


def _mgh10_j(b, x):
    d = x + b[2]
    e = np.exp(b[1] / d)
    return np.column_stack([e, b[0] * e / d, -b[0] * b[1] * e / d**2])


def _eckerle(b, x):
    return b[0] / b[1] * np.exp(-0.5 * ((x - b[2]) / b[1]) ** 2)


def _eckerle_j(b, x):
    d = x - b[2]
    g = np.exp(-0.5 * (d / b[1]) ** 2)
    return np.column_stack([g / b[1], b[0] * g / b[1] ** 2 * (d**2 / b[1] ** 2 - 1), b[0] * g * d / b[1] ** 3])


def _rat43(b, x):
    return b[0] / (1 + np.exp(b[1] - b[2] * x)) ** (1 / b[3])


def _rat43_j(b, x):
    e = np.exp(b[1] - b[2] * x)
    u = 1 + e
    w = u ** (-1 / b[3])
    g = b[0] / b[3] * w / u * e
    return np.column_stack([w, -g, g * x, b[0] * w * np.log(u) / b[3] ** 2])


def _bennett(b, x):
    return b[0] * (b[1] + x) ** (-1 / b[2])


def _bennett_j(b, x):
    u = b[1] + x
    w = u ** (-1 / b[2])
    return np.column_stack([w, -b[0] / b[2] * w / u, b[0] * w * np.log(u) / b[2] ** 2])


_LANCZOS = ("b1*exp(-b2*x) + b3*exp(-b4*x) + b5*exp(-b6*x)", _lanczos, _lanczos_j)
_GAUSS = ("b1*exp(-b2*x) + b3*exp(-(x-b4)**2/b5**2) + b6*exp(-(x-b7)**2/b8**2)", _gauss, _gauss_j)
_CHWIRUT = ("exp(-b1*x)/(b2+b3*x)", _chwirut, _chwirut_j)
_HAHN = ("(b1+b2*x+b3*x**2+b4*x**3)/(1+b5*x+b6*x**2+b7*x**3)", _hahn, _hahn_j)

_MODELS = {
    "Misra1a": ("b1*(1-exp(-b2*x))", _exp_sat, _exp_sat_j),
    "Chwirut2": _CHWIRUT,
    "Chwirut1": _CHWIRUT,
    "Lanczos3": _LANCZOS,
    "Gauss1": _GAUSS,
    "Gauss2": _GAUSS,
    "DanWood": ("b1*x**b2", _danwood, _danwood_j),
    "Misra1b": ("b1*(1-(1+b2*x/2)**(-2))", _misra1b, _misra1b_j),
    "Kirby2": ("(b1+b2*x+b3*x**2)/(1+b4*x+b5*x**2)", _kirby, _kirby_j),
    "Hahn1": _HAHN,
    "Nelson": ("b1 - b2*x1*exp(-b3*x2)", _nelson, _nelson_j),
    "MGH17": ("b1 + b2*exp(-x*b4) + b3*exp(-x*b5)", _mgh17, _mgh17_j),
    "Lanczos1": _LANCZOS,
    "Lanczos2": _LANCZOS,
    "Gauss3": _GAUSS,
    "Misra1c": ("b1*(1-(1+2*b2*x)**(-1/2))", _misra1c, _misra1c_j),
    "Misra1d": ("b1*b2*x*((1+b2*x)**(-1))", _misra1d, _misra1d_j),
    "Roszman1": ("b1 - b2*x - atan(b3/(x-b4))/pi", _roszman, _roszman_j),
    "ENSO": ("b1 + b2*cos(2*pi*x/12) + b3*sin(2*pi*x/12) + b5*cos(2*pi*x/b4) + b6*sin(2*pi*x/b4)"
             " + b8*cos(2*pi*x/b7) + b9*sin(2*pi*x/b7)", _enso, _enso_j),
    "MGH09": ("b1*(x**2+x*b2)/(x**2+x*b3+b4)", _mgh09, _mgh09_j),
    "Thurber": _HAHN,
    "BoxBOD": ("b1*(1-exp(-b2*x))", _exp_sat, _exp_sat_j),
    "Rat42": ("b1/(1+exp(b2-b3*x))", _rat42, _rat42_j),
    "MGH10": ("b1*exp(b2/(x+b3))", _mgh10, _mgh10_j),
    "Eckerle4": ("(b1/b2)*exp(-(x-b3)**2/(2*b2**2))", _eckerle, _eckerle_j),
    "Rat43": ("b1/((1+exp(b2-b3*x))**(1/b4))", _rat43, _rat43_j),
    "Bennett5": ("b1*(b2+x)**(-1/b3)", _bennett, _bennett_j),
}


# ----------------------------------------------------------------------------- parsing
_PARAM = re.compile(r"^\s*b(\d+)\s*=\s*(\S+)\s+(\S+)\s+(\S+)\s+(\S+)\s*$")


def _value(lines, label):
    for ln in lines:
        if ln.strip().startswith(label):
            return ln.split(":", 1)[1].split()[0]
    raise ValueError(f"no {label!r} line")


def _parse(text: str, name: str):
    lines = text.splitlines()
    starts = [k for k, ln in enumerate(lines) if ln.strip().startswith("Data:")]
    if len(starts) < 2:
        raise ValueError(f"{name}: no data block")
    head, body = lines[: starts[-1]], lines[starts[-1] + 1:]
    rows = [[float(t) for t in ln.split()] for ln in body if ln.strip()]
    data = np.array(rows, float)
    params = sorted((int(m.group(1)), m.groups()[1:]) for m in map(_PARAM.match, head) if m)
    if [k for k, _ in params] != list(range(1, len(params) + 1)) or not params:
        raise ValueError(f"{name}: parameters b1..bp not found in order")
    cols = np.array([[float(t) for t in vals] for _, vals in params])
    level = next(ln.split()[0].lower() for ln in head if "Level of Difficulty" in ln)
    span = re.search(r"Data\s+\(lines\s+(\d+)\s+to\s+(\d+)\)", text)
    return dict(data=data, start1=cols[:, 0], start2=cols[:, 1], certified=cols[:, 2], certified_std=cols[:, 3],
                certified_rss=float(_value(head, "Residual Sum of Squares")),
                n_declared=int(_value(head, "Number of Observations")),
                data_lines=int(span.group(2)) - int(span.group(1)) + 1, difficulty=level)


def load(name: str) -> NISTProblem:
    """Parse ``nist_nls/<name>.dat`` into a :class:`NISTProblem` (``name`` as in :func:`names`)."""
    if name not in _MODELS:
        raise KeyError(f"no NIST problem {name!r}; choose from {', '.join(_NAMES)}")
    d = _parse((_DIR / f"{name}.dat").read_text(encoding="utf-8"), name)
    data = d.pop("data")
    y, x = data[:, 0], (data[:, 1] if data.shape[1] == 2 else data[:, 1:])
    if name == "Nelson":
        y = np.log(y)
    expression, f, j = _MODELS[name]
    return NISTProblem(name=name, x=x, y=y, model=f, jac=j, expression=expression, **d)


def load_all() -> list[NISTProblem]:
    """All 27 problems, in NIST's order."""
    return [load(n) for n in _NAMES]
