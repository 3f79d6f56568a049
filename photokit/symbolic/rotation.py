"""Symbolic rotation matrices: the CE597 ``M`` table and the CRO paper's Euler rotation."""

from __future__ import annotations

import sympy as sp

__all__ = [
    "omega", "phi", "kappa", "M_omega", "M_phi", "M_kappa", "opk_matrix", "opk_table",
    "active_rotation", "euler_matrix", "rodrigues", "skew", "vec", "jacobian_vec",
]

omega, phi, kappa = sp.symbols("omega phi kappa", real=True)


def M_omega(w):
    """Passive primary rotation (CE597)."""
    return sp.Matrix([[1, 0, 0], [0, sp.cos(w), sp.sin(w)], [0, -sp.sin(w), sp.cos(w)]])


def M_phi(p):
    """Passive secondary rotation (CE597)."""
    return sp.Matrix([[sp.cos(p), 0, -sp.sin(p)], [0, 1, 0], [sp.sin(p), 0, sp.cos(p)]])


def M_kappa(k):
    """Passive tertiary rotation (CE597)."""
    return sp.Matrix([[sp.cos(k), sp.sin(k), 0], [-sp.sin(k), sp.cos(k), 0], [0, 0, 1]])


def opk_matrix(w=omega, p=phi, k=kappa):
    """``M = M_kappa M_phi M_omega`` (object -> image)."""
    return M_kappa(k) * M_phi(p) * M_omega(w)


def opk_table(w=omega, p=phi, k=kappa) -> dict:
    """The CE597 table ``{"m11": ..., ..., "m33": ...}`` of ``M``'s elements, simplified."""
    M = opk_matrix(w, p, k)
    return {f"m{i + 1}{j + 1}": sp.simplify(M[i, j]) for i in range(3) for j in range(3)}


def skew(u):
    """``[u]x`` of a 3-vector."""
    u = sp.Matrix(u)
    return sp.Matrix([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])


def rodrigues(theta, u):
    """``I + sin(theta) [u]x + (1 - cos(theta)) [u]x^2`` for a unit vector ``u`` (CRO eq. 16)."""
    K = skew(u)
    return sp.eye(3) + sp.sin(theta) * K + (1 - sp.cos(theta)) * K * K


def active_rotation(theta, axis: int):
    """``R(theta, e_axis)`` by the Rodrigues formula."""
    e = [0, 0, 0]
    e[axis] = 1
    return sp.simplify(rodrigues(theta, e))


def euler_matrix(w=omega, p=phi, k=kappa):
    """The CRO paper's ``R(kappa, e3) R(phi, e2) R(omega, e1)`` (eq. 18)."""
    return active_rotation(k, 2) * active_rotation(p, 1) * active_rotation(w, 0)


def vec(A):
    """Column-major vec of a sympy matrix."""
    A = sp.Matrix(A)
    return sp.Matrix([A[i, j] for j in range(A.cols) for i in range(A.rows)])


def jacobian_vec(F, params):
    """``D vec F / D params^T`` (Magnus-Neudecker), e.g. the 9x3 ``D R`` of eq. (19)."""
    return vec(F).jacobian(sp.Matrix(params))
