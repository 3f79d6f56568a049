"""Symbolic collinearity equations and their partial derivatives (CE597; CRO eq. 22)."""

from __future__ import annotations

import numpy as np
import sympy as sp

from .rotation import euler_matrix, kappa, omega, opk_matrix, phi

__all__ = ["SYMBOLS", "collinearity_equations", "collinearity_jacobian", "central_projection_jacobian",
           "lambdify_matrix"]

X, Y, Z, X0, Y0, Z0 = sp.symbols("X Y Z X_0 Y_0 Z_0", real=True)
c = sp.Symbol("c", positive=True)
xp, yp = sp.symbols("x_p y_p", real=True)

#: The symbols of the collinearity equations, by name.
SYMBOLS = {
    "omega": omega, "phi": phi, "kappa": kappa, "X0": X0, "Y0": Y0, "Z0": Z0,
    "X": X, "Y": Y, "Z": Z, "c": c, "xp": xp, "yp": yp,
}


def collinearity_equations(rotation: str = "opk"):
    """``(x, y)`` as sympy expressions: ``x = xp - c U/W``, ``y = yp - c V/W``, ``[U,V,W] = M (X - X0)``.

    ``rotation="opk"`` uses ``M = M_kappa M_phi M_omega``; ``"euler"`` the CRO matrix.
    """
    M = opk_matrix(omega, phi, kappa) if rotation == "opk" else euler_matrix(omega, phi, kappa)
    UVW = M * sp.Matrix([X - X0, Y - Y0, Z - Z0])
    U, V, W = UVW
    return xp - c * U / W, yp - c * V / W


def collinearity_jacobian(wrt=("omega", "phi", "kappa", "X0", "Y0", "Z0"), rotation: str = "opk"):
    """``2 x len(wrt)`` matrix of partial derivatives of the collinearity equations."""
    x, y = collinearity_equations(rotation)
    return sp.Matrix([x, y]).jacobian(sp.Matrix([SYMBOLS[n] for n in wrt]))


def central_projection_jacobian():
    """``D f_P`` of ``f_P(x, y, z) = (x/z, y/z)`` (CRO eq. 22) and its symbols."""
    x, y, z = sp.symbols("x y z", real=True)
    f = sp.Matrix([x / z, y / z])
    return f.jacobian(sp.Matrix([x, y, z])), (x, y, z)


def lambdify_matrix(expr, names):
    """A numpy function of the named symbols, ``f(**values) -> ndarray``, for comparisons."""
    syms = [SYMBOLS[n] for n in names]
    f = sp.lambdify(syms, expr, modules="numpy")

    def call(**values):
        return np.asarray(f(*[values[n] for n in names]), dtype=np.float64)

    return call
