# %% [markdown]
# # Exercise 2 — Collinearity, distortion and the projection matrix
#
# This exercise goes with **chapter 2** (`chapters/02_collinearity.md`). Write each function with
# numpy (and `scipy.linalg.rq` in q5). You may use `photokit.rotation.opk_to_matrix` for $M$ — you
# built it yourself in exercise 1. Image coordinates are in millimetres, x right, y up; the camera
# looks along its $-z$ axis, so points in front of it have $W < 0$.
#
# `data/photo.json` holds a photo taken with the RC10 camera of the slides, used in q1.

# %%
import json

import numpy as np

from photokit.grading import check
from photokit.rotation import opk_to_matrix

with open("data/photo.json", encoding="utf-8") as f:
    photo = json.load(f)
M_photo = opk_to_matrix(*np.deg2rad(photo["omega_phi_kappa_deg"]))

# %% [markdown]
# ## q1 — The collinearity equations (5 points)
#
# Write `collinearity(X, M, X0, c, xp, yp)` returning the `(N, 2)` image coordinates of the `(N, 3)`
# object points `X` (chapter 2, §2.2):
#
# $$[U, V, W]^\top = M (X - X_0),\qquad x = x_p - c\,\frac{U}{W},\qquad y = y_p - c\,\frac{V}{W}.$$
#
# No loop over the points: use array operations.

# %%
def collinearity(X, M, X0, c, xp, yp):
    ### BEGIN SOLUTION
    D = np.asarray(X, dtype=float) - np.asarray(X0, dtype=float)
    UVW = D @ np.asarray(M, dtype=float).T
    return np.column_stack([xp - c * UVW[:, 0] / UVW[:, 2], yp - c * UVW[:, 1] / UVW[:, 2]])
    ### END SOLUTION


# %%
xy_photo = collinearity(np.array(photo["ground_points"]), M_photo, photo["X0"], photo["c"], photo["xp"], photo["yp"])
print(xy_photo)
check("q1")

# %% [markdown]
# ## q2 — Brown's distortion (3 points)
#
# Write `brown_offset(xy, xp, yp, k1, k2, k3, p1, p2)` returning the `(N, 2)` displacements
# $(\Delta x, \Delta y)$ of the CE597 slides (chapter 2, §2.5), with $\bar x = x - x_p$,
# $\bar y = y - y_p$, $r^2 = \bar x^2 + \bar y^2$:
#
# $$\Delta x = \bar x (k_1 r^2 + k_2 r^4 + k_3 r^6) + p_1 (r^2 + 2\bar x^2) + 2 p_2 \bar x \bar y,$$
# $$\Delta y = \bar y (k_1 r^2 + k_2 r^4 + k_3 r^6) + 2 p_1 \bar x \bar y + p_2 (r^2 + 2\bar y^2).$$

# %%
def brown_offset(xy, xp, yp, k1, k2, k3, p1, p2):
    ### BEGIN SOLUTION
    xy = np.asarray(xy, dtype=float)
    xb, yb = xy[:, 0] - xp, xy[:, 1] - yp
    r2 = xb**2 + yb**2
    radial = k1 * r2 + k2 * r2**2 + k3 * r2**3
    dx = xb * radial + p1 * (r2 + 2 * xb**2) + 2 * p2 * xb * yb
    dy = yb * radial + 2 * p1 * xb * yb + p2 * (r2 + 2 * yb**2)
    return np.column_stack([dx, dy])
    ### END SOLUTION


# %%
check("q2")

# %% [markdown]
# ## q3 — Correcting measured coordinates (3 points)
#
# A calibration certificate like the RC10's gives the distortion in the *correction* form: it is
# evaluated at the **measured** coordinates and subtracted, $x = \check x - \Delta(\check x)$
# (chapter 2, §2.5). Write `correct(xy_measured, xp, yp, k1, k2, k3, p1, p2)` returning the
# corrected `(N, 2)` coordinates.

# %%
def correct(xy_measured, xp, yp, k1, k2, k3, p1, p2):
    ### BEGIN SOLUTION
    xy_measured = np.asarray(xy_measured, dtype=float)
    return xy_measured - brown_offset(xy_measured, xp, yp, k1, k2, k3, p1, p2)
    ### END SOLUTION


# %%
check("q3")

# %% [markdown]
# ## q4 — The projection matrix (3 points)
#
# Write `projection_matrix(M, X0, c, xp, yp)` returning the `(3, 4)` matrix $P$ for which
# $P\,[X, Y, Z, 1]^\top \sim [x, y, 1]^\top$ reproduces `collinearity` (chapter 2, §2.6). Hint:
# $x_n = -U/W$, so $P = K\,\operatorname{diag}(-1, -1, 1)\,M\,[I \mid -X_0]$ with Schindler's $K$.

# %%
def projection_matrix(M, X0, c, xp, yp):
    ### BEGIN SOLUTION
    K = np.array([[c, 0.0, xp], [0.0, c, yp], [0.0, 0.0, 1.0]])
    R = np.diag([-1.0, -1.0, 1.0]) @ np.asarray(M, dtype=float)
    return K @ R @ np.column_stack([np.eye(3), -np.asarray(X0, dtype=float)])
    ### END SOLUTION


# %%
check("q4")

# %% [markdown]
# ## q5 — Decomposing a projection matrix (5 points)
#
# Given $P \sim K R [I \mid -X_0]$ (any non-zero scale, either sign), recover $c, x_p, y_p$ and
# $X_0$ (chapter 2, §2.6; Schindler eq. 7). Write `decompose(P)` returning
# `(c, xp, yp, X0)` with `X0` a `(3,)` array. Use `scipy.linalg.rq` on the left $3\times3$ block,
# make the diagonal of $K$ positive, and scale $K$ so that $K_{33} = 1$.

# %%
def decompose(P):
    ### BEGIN SOLUTION
    from scipy.linalg import rq

    P = np.asarray(P, dtype=float)
    A = P[:, :3]
    K, R = rq(A)
    S = np.diag(np.sign(np.diag(K)))
    K = K @ S
    K = K / K[2, 2]
    X0 = -np.linalg.solve(A, P[:, 3])
    return K[0, 0], K[0, 2], K[1, 2], X0
    ### END SOLUTION


# %%
check("q5")

# %% [markdown]
# ## q6 — Derivatives with respect to the projection centre (3 points)
#
# For the least-squares resection of chapter 4 you need $\partial(x, y)/\partial(X_0, Y_0, Z_0)$.
# Differentiate the equations of q1 by hand (the quotient rule; $\partial [U, V, W]^\top / \partial X_0^\top = -M$)
# and write `d_xy_d_X0(X, M, X0, c)` returning an `(N, 2, 3)` array.

# %%
def d_xy_d_X0(X, M, X0, c):
    ### BEGIN SOLUTION
    M = np.asarray(M, dtype=float)
    UVW = (np.asarray(X, dtype=float) - np.asarray(X0, dtype=float)) @ M.T
    U, V, W = UVW[:, 0], UVW[:, 1], UVW[:, 2]
    # d(U/W) = (dU W - U dW) / W^2 with dUVW/dX0 = -M
    dxn = (-M[0][None, :] * W[:, None] + U[:, None] * M[2][None, :]) / W[:, None] ** 2
    dyn = (-M[1][None, :] * W[:, None] + V[:, None] * M[2][None, :]) / W[:, None] ** 2
    return np.stack([-c * dxn, -c * dyn], axis=1)
    ### END SOLUTION


# %%
check("q6")

# %% tags=["instructor"]
# Instructor check (removed from the release): the solutions agree with photokit.
from photokit import camera as _cam
from photokit import collinearity as _col

_X = np.array(photo["ground_points"])
assert np.allclose(xy_photo, _col.project(_X, M_photo, photo["X0"], photo["c"], photo["xp"], photo["yp"]))
_J = _col.project_jacobians(_X, np.deg2rad(photo["omega_phi_kappa_deg"]), photo["X0"], photo["c"],
                            photo["xp"], photo["yp"])
assert np.allclose(d_xy_d_X0(_X, M_photo, photo["X0"], photo["c"]), _J.d_eo[:, :, 3:])

# %%
### BEGIN HIDDEN TESTS
_P = projection_matrix(M_photo, photo["X0"], photo["c"], photo["xp"], photo["yp"])
assert np.allclose(decompose(-3.0 * _P)[3], photo["X0"])
### END HIDDEN TESTS
