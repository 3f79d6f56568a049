# %% [markdown]
# # Exercise 4 — Single-image orientation
#
# This exercise goes with **chapter 4** (`chapters/04_resection.md`). Use numpy; in q5 you may use
# `photokit.collinearity.project` and `project_jacobians` (chapter 2) — the point is the adjustment
# step, not the derivatives. Image coordinates are photogrammetric millimetres, x right, y up.

# %%
import numpy as np

from photokit.collinearity import project, project_jacobians
from photokit.grading import check
from photokit.rotation import opk_to_matrix

# %% [markdown]
# ## q1 — The two DLT rows of one point (3 points)
#
# The condition $[x]_\times P X = 0$ gives, for the homogeneous $X = (X, Y, Z, 1)$ and $p$ the rows of
# $P$ stacked, the two rows $(0^\top, -X^\top, yX^\top)$ and $(X^\top, 0^\top, -xX^\top)$ (chapter 4,
# §4.1). Write `dlt_rows(x, y, X, Y, Z)` returning them as a `(2, 12)` array.

# %%
def dlt_rows(x, y, X, Y, Z):
    ### BEGIN SOLUTION
    Xh = np.array([X, Y, Z, 1.0])
    return np.vstack([np.r_[np.zeros(4), -Xh, y * Xh], np.r_[Xh, np.zeros(4), -x * Xh]])
    ### END SOLUTION


# %%
check("q1")

# %% [markdown]
# ## q2 — Solving the DLT by the SVD (5 points)
#
# Write `dlt_solve(x, X)` for `(N, 2)` image and `(N, 3)` object points (N ≥ 6): stack the rows of q1,
# take the right singular vector of the smallest singular value, and reshape it to the `(3, 4)`
# matrix $P$ (any scale). No normalisation is needed for the small coordinates of the tests.

# %%
def dlt_solve(x, X):
    ### BEGIN SOLUTION
    A = np.vstack([dlt_rows(xi, yi, *Xi) for (xi, yi), Xi in zip(np.asarray(x), np.asarray(X))])
    return np.linalg.svd(A)[2][-1].reshape(3, 4)
    ### END SOLUTION


# %%
check("q2")

# %% [markdown]
# ## q3 — The projection centre of P (3 points)
#
# $P = [A \mid a]$ with $A = KR$ and $a = -KRX_0$ (Schindler eq. 7), so $X_0 = -A^{-1}a$. Write
# `camera_centre(P)` returning the `(3,)` centre. (It is also the null vector of $P$.)

# %%
def camera_centre(P):
    ### BEGIN SOLUTION
    P = np.asarray(P, dtype=float)
    return -np.linalg.solve(P[:, :3], P[:, 3])
    ### END SOLUTION


# %%
check("q3")

# %% [markdown]
# ## q4 — The angles between three rays (3 points)
#
# Grunert's solution starts from the angles between the rays $j_i \propto (x_i, y_i, -c)$ of three
# image points (chapter 4, §4.3). Write `ray_cosines(x, c)` for `(3, 2)` image points returning
# `np.array([cos_alpha, cos_beta, cos_gamma])` with $\alpha$ between rays 2 and 3, $\beta$ between
# 1 and 3, $\gamma$ between 1 and 2.

# %%
def ray_cosines(x, c):
    ### BEGIN SOLUTION
    x = np.asarray(x, dtype=float)
    j = np.column_stack([x, np.full(len(x), -c)])
    j = j / np.linalg.norm(j, axis=1, keepdims=True)
    return np.array([j[1] @ j[2], j[0] @ j[2], j[0] @ j[1]])
    ### END SOLUTION


# %%
check("q4")

# %% [markdown]
# ## q5 — One Gauss-Newton step of the space resection (5 points)
#
# The unknowns are $q = (\omega, \varphi, \kappa, X_0, Y_0, Z_0)$. Linearise at $q$:
# the misclosure $y = x_\text{obs} - x(q)$ (flattened `x1, y1, x2, y2, ...`; $y$ as in chapter 3),
# $A = \partial x/\partial q$ from `project_jacobians(X, q[:3], q[3:], c).d_eo.reshape(-1, 6)`, and
# return $q + \Delta q$ with $\Delta q = (A^\top A)^{-1} A^\top y$ (chapter 3, §3.5; chapter 4, §4.4).
# Write `gauss_newton_step(x, X, c, q)` returning the new `(6,)` vector.

# %%
def gauss_newton_step(x, X, c, q):
    ### BEGIN SOLUTION
    q = np.asarray(q, dtype=float)
    pred = project(X, opk_to_matrix(*q[:3]), q[3:], c, allow_behind=True)
    ell = (np.asarray(x, dtype=float) - pred).ravel()
    A = project_jacobians(X, q[:3], q[3:], c, allow_behind=True).d_eo.reshape(-1, 6)
    return q + np.linalg.solve(A.T @ A, A.T @ ell)
    ### END SOLUTION


# %%
check("q5")

# %% [markdown]
# ## q6 — sigma0 of a resection (2 points)
#
# Write `resection_sigma0(residuals)` for the `(N, 2)` residuals of an unweighted resection of N
# points: $\hat\sigma_0 = \sqrt{v^\top v / r}$ with the redundancy $r = 2N - 6$. (DeWitt's program
# divides by $2N$ — a known bug; chapter 4, §4.5.)

# %%
def resection_sigma0(residuals):
    ### BEGIN SOLUTION
    v = np.asarray(residuals, dtype=float).ravel()
    return float(np.sqrt(v @ v / (v.size - 6)))
    ### END SOLUTION


# %%
check("q6")

# %% tags=["instructor"]
# Instructor check (removed from the release).
from photokit import resection as _rs
from photokit.datasets import resection_sample as _sample

_s = _sample("dewitt_resect_sample")
_r = _rs.resect(_s["x"], _s["X"], _s["c"])
assert abs(resection_sigma0(_r.residuals) - _r.sigma0) < 1e-12
_q = np.r_[_r.angles, _r.X0]
assert np.allclose(gauss_newton_step(_s["x"], _s["X"], _s["c"], _q), _q, atol=1e-6)

# %%
### BEGIN HIDDEN TESTS
assert abs(ray_cosines(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), 1.0)[2] - 1 / np.sqrt(2)) < 1e-12
### END HIDDEN TESTS
