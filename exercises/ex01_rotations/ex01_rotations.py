# %% [markdown]
# # Exercise 1 — Rotation matrices
#
# This exercise goes with **chapter 1** (`chapters/01_rotations.md`). Write each function with
# numpy only — no `photokit`, no `scipy.spatial.transform`: the point is to build the matrices
# yourself. Angles are in **radians**.
#
# After each question run its self-check cell: `check("q1")` runs the public tests of question 1
# against your function and prints what is wrong. More (hidden) tests are run when you submit.

# %%
import numpy as np

from photokit.grading import check

# %% [markdown]
# ## q1 — The omega-phi-kappa matrix (5 points)
#
# Write `build_M(omega, phi, kappa)` returning the photogrammetric object→image matrix
# $M = M_\kappa M_\varphi M_\omega$ of the CE597 slides (chapter 1, §1.2–1.3), with the *passive*
# elementary rotations
#
# $$M_\omega = \begin{bmatrix}1&0&0\\0&\cos\omega&\sin\omega\\0&-\sin\omega&\cos\omega\end{bmatrix},\quad
# M_\varphi = \begin{bmatrix}\cos\varphi&0&-\sin\varphi\\0&1&0\\\sin\varphi&0&\cos\varphi\end{bmatrix},\quad
# M_\kappa = \begin{bmatrix}\cos\kappa&\sin\kappa&0\\-\sin\kappa&\cos\kappa&0\\0&0&1\end{bmatrix}.$$
#
# Return a `(3, 3)` numpy array of floats.

# %%
def build_M(omega, phi, kappa):
    ### BEGIN SOLUTION
    cw, sw = np.cos(omega), np.sin(omega)
    cp, sp = np.cos(phi), np.sin(phi)
    ck, sk = np.cos(kappa), np.sin(kappa)
    Mw = np.array([[1.0, 0.0, 0.0], [0.0, cw, sw], [0.0, -sw, cw]])
    Mp = np.array([[cp, 0.0, -sp], [0.0, 1.0, 0.0], [sp, 0.0, cp]])
    Mk = np.array([[ck, sk, 0.0], [-sk, ck, 0.0], [0.0, 0.0, 1.0]])
    return Mk @ Mp @ Mw
    ### END SOLUTION


# %%
check("q1")

# %% [markdown]
# ## q2 — Orthogonality conditions (3 points)
#
# A rotation's nine elements satisfy six conditions (CE597, "orthogonality conditions"; chapter 1,
# §1.1): the three columns have unit length and are mutually orthogonal. Write
# `orthogonality_residuals(R)` returning the six residuals as a numpy array of shape `(6,)`, in this
# order:
#
# $$\|r_1\|^2 - 1,\ \|r_2\|^2 - 1,\ \|r_3\|^2 - 1,\ r_1\cdot r_2,\ r_1\cdot r_3,\ r_2\cdot r_3$$
#
# where $r_j$ is column $j$ of `R`. For a rotation all six are (numerically) zero.

# %%
def orthogonality_residuals(R):
    ### BEGIN SOLUTION
    R = np.asarray(R, dtype=float)
    r1, r2, r3 = R[:, 0], R[:, 1], R[:, 2]
    return np.array([r1 @ r1 - 1.0, r2 @ r2 - 1.0, r3 @ r3 - 1.0, r1 @ r2, r1 @ r3, r2 @ r3])
    ### END SOLUTION


# %%
check("q2")

# %% [markdown]
# ## q3 — Extracting the angles (4 points)
#
# Write `extract_opk(M)` returning `np.array([omega, phi, kappa])` for a matrix
# $M = M_\kappa M_\varphi M_\omega$, with $\varphi \in [-\pi/2, \pi/2]$ and $\omega, \kappa \in (-\pi, \pi]$
# (chapter 1, §1.6). Use `np.arctan2`, not `np.arctan`: the quadrant matters. You may assume
# $\cos\varphi \neq 0$.

# %%
def extract_opk(M):
    ### BEGIN SOLUTION
    M = np.asarray(M, dtype=float)
    phi = np.arctan2(M[2, 0], np.hypot(M[0, 0], M[1, 0]))
    omega = np.arctan2(-M[2, 1], M[2, 2])
    kappa = np.arctan2(-M[1, 0], M[0, 0])
    return np.array([omega, phi, kappa])
    ### END SOLUTION


# %%
check("q3")

# %% [markdown]
# ## q4 — A partial derivative by hand (3 points)
#
# Least squares needs the derivatives of $M$ (chapter 1, §1.7). Derive $\partial M / \partial\kappa$
# by hand — only $M_\kappa$ depends on $\kappa$ — and write `dM_dkappa(omega, phi, kappa)`
# returning it as a `(3, 3)` array. (Check yourself: the result equals $-[e_3]_\times M$.)

# %%
def dM_dkappa(omega, phi, kappa):
    ### BEGIN SOLUTION
    ck, sk = np.cos(kappa), np.sin(kappa)
    dMk = np.array([[-sk, ck, 0.0], [-ck, -sk, 0.0], [0.0, 0.0, 0.0]])
    cw, sw = np.cos(omega), np.sin(omega)
    cp, sp = np.cos(phi), np.sin(phi)
    Mw = np.array([[1.0, 0.0, 0.0], [0.0, cw, sw], [0.0, -sw, cw]])
    Mp = np.array([[cp, 0.0, -sp], [0.0, 1.0, 0.0], [sp, 0.0, cp]])
    return dMk @ Mp @ Mw
    ### END SOLUTION


# %%
check("q4")

# %% [markdown]
# ## q5 — The Rodrigues formula (2 points)
#
# The CRO paper (eq. 16; chapter 1, §1.2) builds an *active* rotation by $\vartheta$ about an axis $u$:
#
# $$R(\vartheta, u) = I + \sin\vartheta\,[u]_\times + (1 - \cos\vartheta)\,[u]_\times^2 .$$
#
# Write `rodrigues(theta, axis)` for any non-zero `axis` (normalise it first) returning a `(3, 3)`
# array.

# %%
def rodrigues(theta, axis):
    ### BEGIN SOLUTION
    u = np.asarray(axis, dtype=float)
    u = u / np.linalg.norm(u)
    K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return np.eye(3) + np.sin(theta) * K + (1.0 - np.cos(theta)) * (K @ K)
    ### END SOLUTION


# %%
check("q5")

# %% tags=["instructor"]
# Instructor check (removed from the release): the solutions agree with photokit.
from photokit import rotation as _rot

_a = (0.3, -0.4, 2.0)
assert np.allclose(build_M(*_a), _rot.opk_to_matrix(*_a))
assert np.allclose(dM_dkappa(*_a), _rot.unvec(_rot.opk_jacobian(*_a)[:, 2], 3))
assert np.allclose(rodrigues(0.7, [1, 2, 2]), _rot.rodrigues(0.7, [1, 2, 2]))

# %%
### BEGIN HIDDEN TESTS
assert np.allclose(extract_opk(build_M(3.0, -1.2, -2.9)), [3.0, -1.2, -2.9])
### END HIDDEN TESTS
