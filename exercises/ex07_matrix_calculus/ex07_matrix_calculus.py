# %% [markdown]
# # Exercise 7 — Matrix differential calculus: vec, Kronecker and the Jacobians of CRO-BBA
#
# This exercise goes with **chapter 7** (`chapters/07_matrix_calculus.md`) and appendices A-C of
# Maset, Magri, Toschi and Fusiello (2020). Use numpy; `photokit.rotation.euler_to_matrix` and
# `photokit.rotation.skew` may be used, `photokit.rotation.euler_jacobian` and `photokit.rig` may
# not (the tests compare against them). Conventions: $\operatorname{vec}$ stacks the **columns** of a
# matrix (numpy: `A.ravel(order="F")`); the Jacobian of $F(X)$ is
# $\mathcal{D}F = \partial \operatorname{vec}F / \partial (\operatorname{vec}X)^\top$; the active Euler
# rotation is $R = R(\kappa, e_3)\,R(\varphi, e_2)\,R(\omega, e_1)$.

# %%
import numpy as np

from photokit.grading import check
from photokit.rotation import euler_to_matrix, skew

# %% [markdown]
# ## q1 — vec and the Kronecker product (2 points)
#
# Write `vec(A)` returning the column-major stacking of a matrix as a 1-D array, and
# `vec_matrix(A, B)` returning the matrix $K$ with $\operatorname{vec}(AXB) = K\operatorname{vec}X$ for
# every $X$ of matching shape.

# %%
def vec(A):
    ### BEGIN SOLUTION
    return np.asarray(A, float).ravel(order="F")
    ### END SOLUTION


def vec_matrix(A, B):
    ### BEGIN SOLUTION
    return np.kron(np.asarray(B, float).T, np.asarray(A, float))
    ### END SOLUTION


# %%
check("q1")

# %% [markdown]
# ## q2 — The commutation matrix (1 point)
#
# The commutation matrix $K_{mn}$ is the $mn \times mn$ permutation with
# $\operatorname{vec}(X^\top) = K_{mn}\operatorname{vec}X$ for every $m \times n$ matrix $X$. Write
# `commutation(m, n)`.

# %%
def commutation(m, n):
    ### BEGIN SOLUTION
    K = np.zeros((m * n, m * n))
    for i in range(m):
        for j in range(n):
            K[i * n + j, j * m + i] = 1.0  # vec(X') at (j, i) <- vec(X) at (i, j)
    return K
    ### END SOLUTION


# %%
check("q2")

# %% [markdown]
# ## q3 — The Jacobian of the Euler rotation (3 points)
#
# With $R(\theta, e) = \exp(\theta[e]_\times)$ the derivative of an elementary rotation is
# $\partial R(\theta, e)/\partial\theta = [e]_\times R(\theta, e)$. Write `euler_DR(omega, phi, kappa)`
# returning the $9 \times 3$ matrix
# $\mathcal{D}R = [\operatorname{vec}\partial R/\partial\omega,\ \operatorname{vec}\partial R/\partial\varphi,\
# \operatorname{vec}\partial R/\partial\kappa]$ (the paper's eq. 19).

# %%
def euler_DR(omega, phi, kappa):
    ### BEGIN SOLUTION
    e1, e2, e3 = np.eye(3)
    Rw, Rp, Rk = euler_to_matrix(omega, 0, 0), euler_to_matrix(0, phi, 0), euler_to_matrix(0, 0, kappa)
    dw = Rk @ Rp @ skew(e1) @ Rw
    dp = Rk @ skew(e2) @ Rp @ Rw
    dk = skew(e3) @ Rk @ Rp @ Rw
    return np.column_stack([d.ravel(order="F") for d in (dw, dp, dk)])
    ### END SOLUTION


# %%
check("q3")

# %% [markdown]
# ## q4 — The Jacobian of the central projection (1 point)
#
# The central projection is $f_P(W) = (w_1/w_3,\ w_2/w_3)$. Write `Dfp(W)` returning the $2 \times 3$
# Jacobian $\mathcal{D}f_P(W)$ (the paper's eq. 22) for a point `W` of shape `(3,)`.

# %%
def Dfp(W):
    ### BEGIN SOLUTION
    x, y, z = np.asarray(W, float)
    return np.array([[1 / z, 0.0, -x / z**2], [0.0, 1 / z, -y / z**2]])
    ### END SOLUTION


# %%
check("q4")

# %% [markdown]
# ## q5 — The block $J_E$ of a rig observation (2 points)
#
# A point $X$ seen by rig camera $\tau$ at epoch $\nu$ projects to $f_P(X')$ with
# $X' = R_\tau(R_\nu X + t_\nu) + t_\tau$. Poses are rows `g = [omega, phi, kappa, t1, t2, t3]`. Write
# `J_E(X, g_nu, g_tau)` returning the $2 \times 3$ derivative of the projection with respect to the
# point (the paper's eq. 8), for `X` of shape `(3,)`.

# %%
def J_E(X, g_nu, g_tau):
    ### BEGIN SOLUTION
    X, g_nu, g_tau = (np.asarray(a, float) for a in (X, g_nu, g_tau))
    R_nu, R_tau = euler_to_matrix(*g_nu[:3]), euler_to_matrix(*g_tau[:3])
    Xp = R_tau @ (R_nu @ X + g_nu[3:]) + g_tau[3:]
    return Dfp(Xp) @ R_tau @ R_nu
    ### END SOLUTION


# %%
check("q5")

# %% tags=["instructor"]
# Instructor check (removed from the release): the solution agrees with photokit.
from photokit.rig import cro_blocks  # noqa: E402
from photokit.rotation import euler_jacobian  # noqa: E402

_rng = np.random.default_rng(7)
_a = _rng.normal(size=3)
assert np.allclose(euler_DR(*_a), euler_jacobian(*_a))
_X = _rng.normal(size=3)
_gn = np.r_[0.1 * _rng.normal(size=3), 0.0, 0.0, 12.0]
_gt = np.r_[0.3, -0.2, 0.1, 0.1, -0.2, 0.05]
assert np.allclose(J_E(_X, _gn, _gt), cro_blocks(_X[None], _gn[None], _gt[None])["J_E"][0])
