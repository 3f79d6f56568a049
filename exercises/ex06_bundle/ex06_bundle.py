# %% [markdown]
# # Exercise 6 — Bundle block adjustment: structure and the Schur complement
#
# This exercise goes with **chapter 6** (`chapters/06_bundle_adjustment.md`). Use numpy only. The
# camera-side unknowns of an image are 6 numbers (three angles and the projection centre), a point
# has 3; the interior orientation and the control are known and errorless.

# %%
import numpy as np

from photokit.grading import check

# %% [markdown]
# ## q1 — Equations, unknowns, redundancy (2 points)
#
# The CE597 slides count a block of 4 images in two strips, each image seeing 6 points of which 4
# are tie points: 48 equations, 36 unknowns, redundancy 12 (chapter 6, §6.1). Write
# `block_counts(n_images, n_tie, obs_per_image)` returning the tuple `(equations, unknowns, redundancy)`
# for any such block (every observation gives 2 equations).

# %%
def block_counts(n_images, n_tie, obs_per_image):
    ### BEGIN SOLUTION
    equations = 2 * n_images * obs_per_image
    unknowns = 6 * n_images + 3 * n_tie
    return equations, unknowns, equations - unknowns
    ### END SOLUTION


# %%
check("q1")

# %% [markdown]
# ## q2 — The normal-matrix blocks of one point (3 points)
#
# A point seen in $k$ images has, per observation $i$, the Jacobian blocks $J_{c,i}$ (2×6, with
# respect to its image) and $J_{X,i}$ (2×3, with respect to the point). Write
# `normal_blocks(Jc, JX)` for `Jc` of shape `(k, 2, 6)` and `JX` of shape `(k, 2, 3)` returning the
# tuple `(U, W, V)`: the image blocks $U_i = J_{c,i}^\top J_{c,i}$ `(k, 6, 6)`, the coupling blocks
# $W_i = J_{c,i}^\top J_{X,i}$ `(k, 6, 3)` and the point block $V = \sum_i J_{X,i}^\top J_{X,i}$ `(3, 3)`
# (chapter 6, §6.2).

# %%
def normal_blocks(Jc, JX):
    ### BEGIN SOLUTION
    Jc = np.asarray(Jc, dtype=float)
    JX = np.asarray(JX, dtype=float)
    U = np.swapaxes(Jc, 1, 2) @ Jc
    W = np.swapaxes(Jc, 1, 2) @ JX
    V = np.sum(np.swapaxes(JX, 1, 2) @ JX, axis=0)
    return U, W, V
    ### END SOLUTION


# %%
check("q2")

# %% [markdown]
# ## q3 — The reduced camera system (4 points)
#
# With $N = \begin{bmatrix} U & W \\ W^\top & V\end{bmatrix}$, $V$ block-diagonal over the points, the
# reduced system is $\bar N = U - W V^{-1} W^\top$ and $\bar n = n_c - W V^{-1} n_p$ (chapter 6, §6.3).
# Write `reduced_system(U, W, V_blocks, nc, np_)` for a dense `U` `(c, c)`, a dense `W` `(c, 3P)`,
# `V_blocks` `(P, 3, 3)` and the right-hand sides `nc` `(c,)`, `np_` `(3P,)`, returning `(Nbar, nbar)`.
# Invert the $3\times3$ blocks one by one — not the whole of $V$.

# %%
def reduced_system(U, W, V_blocks, nc, np_):
    ### BEGIN SOLUTION
    Vinv = np.linalg.inv(np.asarray(V_blocks, dtype=float))  # batched 3x3 inverses
    P = len(Vinv)
    Vinv_full = np.zeros((3 * P, 3 * P))
    for p in range(P):
        Vinv_full[3 * p:3 * p + 3, 3 * p:3 * p + 3] = Vinv[p]
    WV = np.asarray(W, dtype=float) @ Vinv_full
    return np.asarray(U, dtype=float) - WV @ np.asarray(W, dtype=float).T, np.asarray(nc, dtype=float) - WV @ np.asarray(np_, dtype=float)
    ### END SOLUTION


# %%
check("q3")

# %% [markdown]
# ## q4 — Back-substitution of the points (3 points)
#
# Once $\delta c$ is known, every point follows from its own 3×3 system:
# $\delta p = V^{-1}(n_p - W^\top \delta c)$. Write `back_substitute(W, V_blocks, np_, dc)` returning
# $\delta p$ as a `(P, 3)` array.

# %%
def back_substitute(W, V_blocks, np_, dc):
    ### BEGIN SOLUTION
    rhs = (np.asarray(np_, dtype=float) - np.asarray(W, dtype=float).T @ np.asarray(dc, dtype=float)).reshape(-1, 3)
    return np.linalg.solve(np.asarray(V_blocks, dtype=float), rhs[:, :, None])[:, :, 0]
    ### END SOLUTION


# %%
check("q4")

# %% [markdown]
# ## q5 — sigma0 of a bundle (2 points)
#
# photokit reports the cost $\tfrac12 \sum (v/\sigma)^2$. Write `sigma0_from_cost(cost, redundancy)`
# returning $\hat\sigma_0 = \sqrt{v^\top P v / r}$ (chapter 6; the CRO paper's eq. 9).

# %%
def sigma0_from_cost(cost, redundancy):
    ### BEGIN SOLUTION
    return float(np.sqrt(2.0 * cost / redundancy))
    ### END SOLUTION


# %%
check("q5")

# %% tags=["instructor"]
# Instructor check (removed from the release): the solution's Schur step equals the full solve.
_rng = np.random.default_rng(0)
_A = _rng.normal(size=(40, 12 + 9))
_N = _A.T @ _A
_n = _A.T @ _rng.normal(size=40)
_Vb = np.stack([_N[12 + 3 * p:15 + 3 * p, 12 + 3 * p:15 + 3 * p] for p in range(3)])
_Nb = _N.copy()
for _p in range(3):  # make V block-diagonal, as in a bundle
    for _q in range(3):
        if _p != _q:
            _Nb[12 + 3 * _p:15 + 3 * _p, 12 + 3 * _q:15 + 3 * _q] = 0
_S, _b = reduced_system(_Nb[:12, :12], _Nb[:12, 12:], _Vb, _n[:12], _n[12:])
_dc = np.linalg.solve(_S, _b)
_full = np.linalg.solve(_Nb, _n)
assert np.allclose(_dc, _full[:12]) and np.allclose(back_substitute(_Nb[:12, 12:], _Vb, _n[12:], _dc).ravel(), _full[12:])

# %%
### BEGIN HIDDEN TESTS
assert block_counts(4, 4, 6) == (48, 36, 12)
### END HIDDEN TESTS
