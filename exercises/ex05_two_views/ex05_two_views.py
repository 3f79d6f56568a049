# %% [markdown]
# # Exercise 5 — Two views, triangulation and absolute orientation
#
# This exercise goes with **chapter 5** (`chapters/05_two_views.md`). Use numpy (and
# `photokit.rotation.opk_to_matrix` in q5). Camera 1 is $[I \mid 0]$, camera 2 is $[R \mid t]$
# ($X_2 = R X_1 + t$); normalised image coordinates are $x = (X/Z, Y/Z)$.

# %%
import numpy as np

from photokit.grading import check
from photokit.rotation import opk_to_matrix

# %% [markdown]
# ## q1 — The essential matrix of a pose (3 points)
#
# Write `essential_from_pose(R, t)` returning $E = [t]_\times R$ (chapter 5, §5.1), a `(3, 3)` array.

# %%
def essential_from_pose(R, t):
    ### BEGIN SOLUTION
    t = np.asarray(t, dtype=float)
    tx = np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])
    return tx @ np.asarray(R, dtype=float)
    ### END SOLUTION


# %%
check("q1")

# %% [markdown]
# ## q2 — The epipolar constraint (3 points)
#
# Write `epipolar_residuals(F, x1, x2)` returning, for `(N, 2)` points, the `(N,)` values
# $\tilde x_2^\top F \tilde x_1$ with $\tilde x = (x, y, 1)$. For true correspondences they vanish.

# %%
def epipolar_residuals(F, x1, x2):
    ### BEGIN SOLUTION
    h1 = np.column_stack([np.asarray(x1, dtype=float), np.ones(len(x1))])
    h2 = np.column_stack([np.asarray(x2, dtype=float), np.ones(len(x2))])
    return np.sum((h2 @ np.asarray(F, dtype=float)) * h1, axis=1)
    ### END SOLUTION


# %%
check("q2")

# %% [markdown]
# ## q3 — Linear triangulation (5 points)
#
# For each point stack the four rows $x_k P_k^{(3)} - P_k^{(1)}$ and $y_k P_k^{(3)} - P_k^{(2)}$ of the
# two cameras ($P^{(i)}$ the rows of $P$), take the SVD null vector and dehomogenise (chapter 5, §5.4).
# Write `triangulate_two(P1, P2, x1, x2)` returning the `(N, 3)` points.

# %%
def triangulate_two(P1, P2, x1, x2):
    ### BEGIN SOLUTION
    out = []
    for a, b in zip(np.asarray(x1, dtype=float), np.asarray(x2, dtype=float)):
        A = np.vstack([a[0] * P1[2] - P1[0], a[1] * P1[2] - P1[1], b[0] * P2[2] - P2[0], b[1] * P2[2] - P2[1]])
        Xh = np.linalg.svd(A)[2][-1]
        out.append(Xh[:3] / Xh[3])
    return np.array(out)
    ### END SOLUTION


# %%
check("q3")

# %% [markdown]
# ## q4 — The parallax equations (3 points)
#
# For a normal (vertical) stereo pair in Wolf's model frame — left photo at $(0, 0, c)$, right photo at
# $(b, 0, c)$, both with $M = I$ — a point with left image coordinates $(x_l, y_l)$ and $x$-parallax
# $p = x_l - x_r$ lies at $X = b\,x_l/p$, $Y = b\,y_l/p$, $Z = c - b\,c/p$ (chapter 5, §5.3). Write
# `parallax_point(xl, yl, xr, c, b)` returning `np.array([X, Y, Z])`.

# %%
def parallax_point(xl, yl, xr, c, b):
    ### BEGIN SOLUTION
    p = xl - xr
    return np.array([b * xl / p, b * yl / p, c - b * c / p])
    ### END SOLUTION


# %%
check("q4")

# %% [markdown]
# ## q5 — Applying a 3D similarity (4 points)
#
# Wolf's seven-parameter transformation is $X = s\,M^\top x + T$ with $M$ the omega-phi-kappa matrix
# (chapter 5, §5.5). Write `helmert_apply(s, omega, phi, kappa, T, x)` for `(N, 3)` model points.

# %%
def helmert_apply(s, omega, phi, kappa, T, x):
    ### BEGIN SOLUTION
    M = opk_to_matrix(omega, phi, kappa)
    return s * np.asarray(x, dtype=float) @ M + np.asarray(T, dtype=float)
    ### END SOLUTION


# %%
check("q5")

# %% tags=["instructor"]
# Instructor check (removed from the release).
from photokit import similarity as _sim
from photokit.datasets import load_json as _load

_cp = np.array(list(_load("dewitt_3dconf_sample")["input"]["common_points_xarb_yarb_zarb_Xctrl_Yctrl_Zctrl"].values()))
_h = _sim.helmert_3d(_cp[:, :3], _cp[:, 3:])
assert np.allclose(helmert_apply(_h.s, _h.omega, _h.phi, _h.kappa, _h.T, _cp[:, :3]), _h.apply(_cp[:, :3]))

# %%
### BEGIN HIDDEN TESTS
assert np.allclose(parallax_point(10.0, 5.0, -80.0, 150.0, 90.0), [10.0, 5.0, 0.0])
### END HIDDEN TESTS
