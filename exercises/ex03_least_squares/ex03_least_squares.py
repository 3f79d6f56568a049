# %% [markdown]
# # Exercise 3 — Least-squares adjustment
#
# This exercise goes with **chapter 3** (`chapters/03_least_squares.md`). Use numpy only (no
# `photokit.lsq`, no `np.linalg.lstsq`): build the formulas yourself. The weights are given as a
# vector `p` of length $n$ (uncorrelated observations, $P = \operatorname{diag}(p)$).

# %%
import numpy as np

from photokit.grading import check

# %% [markdown]
# ## q1 — The normal equations by hand (3 points)
#
# For the Gauss-Markov model $y = Ax + e$, $e \sim (0, \sigma_0^2 P^{-1})$ (chapter 3, §3.1), write
# `normal_equations(A, y, p)` returning the tuple `(N, n)` with $N = A^\top P A$ and $n = A^\top P y$.

# %%
def normal_equations(A, y, p):
    ### BEGIN SOLUTION
    A = np.asarray(A, dtype=float)
    p = np.asarray(p, dtype=float)
    PA = p[:, None] * A
    return PA.T @ A, PA.T @ np.asarray(y, dtype=float)
    ### END SOLUTION


# %%
check("q1")

# %% [markdown]
# ## q2 — sigma0 and the redundancy (3 points)
#
# Given an estimate `x`, write `sigma0_and_redundancy(A, y, p, x)` returning the tuple
# `(sigma0, r)`: the a posteriori $\hat\sigma_0 = \sqrt{\tilde e^\top P \tilde e / r}$ with
# $\tilde e = y - A x$ and the redundancy $r = n - u$ (an `int`).

# %%
def sigma0_and_redundancy(A, y, p, x):
    ### BEGIN SOLUTION
    A = np.asarray(A, dtype=float)
    e = np.asarray(y, dtype=float) - A @ np.asarray(x, dtype=float)
    r = A.shape[0] - A.shape[1]
    return float(np.sqrt(np.sum(np.asarray(p, dtype=float) * e**2) / r)), int(r)
    ### END SOLUTION


# %%
check("q2")

# %% [markdown]
# ## q3 — One Gauss-Newton iteration: the radius of a circle (3 points)
#
# The CE597 slides estimate a radius $R$ from measured areas, $A_\text{obs} = \pi R^2 + e$, by
# linearising at $R_0$: $y = A_\text{obs} - \pi R_0^2$, $A = 2\pi R_0$ (chapter 3, §3.5). Write
# `radius_step(areas, R0)` returning the improved value $R_1 = R_0 + \Delta R$ after **one**
# iteration with equal weights.

# %%
def radius_step(areas, R0):
    ### BEGIN SOLUTION
    areas = np.asarray(areas, dtype=float)
    y = areas - np.pi * R0**2
    a = np.full(areas.size, 2 * np.pi * R0)
    return float(R0 + (a @ y) / (a @ a))
    ### END SOLUTION


# %%
check("q3")

# %% [markdown]
# ## q4 — Normalised residuals (3 points)
#
# Baarda's test statistic for uncorrelated observations is $w_i = \tilde e_i / (\sigma_i \sqrt{r_i})$
# with $\sigma_i = \sigma_0/\sqrt{p_i}$ (the **a priori** $\sigma_0$), the redundancy numbers
# $r_i = (Q_{vv} P)_{ii}$ and $Q_{vv} = P^{-1} - A (A^\top P A)^{-1} A^\top$ (chapter 3, §3.3 and §3.8).
# Write `normalized_residuals(A, y, p, sigma0_prior)` returning all $w_i$ as an `(n,)` array (estimate
# $\hat x$ yourself with the normal equations).

# %%
def normalized_residuals(A, y, p, sigma0_prior):
    ### BEGIN SOLUTION
    A = np.asarray(A, dtype=float)
    y = np.asarray(y, dtype=float)
    p = np.asarray(p, dtype=float)
    N, n = normal_equations(A, y, p)
    Qxx = np.linalg.inv(N)
    e = y - A @ (Qxx @ n)
    r_i = 1.0 - p * np.sum((A @ Qxx) * A, axis=1)
    return e / (sigma0_prior / np.sqrt(p) * np.sqrt(r_i))
    ### END SOLUTION


# %%
check("q4")

# %% [markdown]
# ## q5 — Finding a blunder (3 points)
#
# Write `find_blunder(A, y, p, sigma0_prior, k=3.29)` returning the index of the observation with
# the largest $|w_i|$ if that exceeds the critical value `k` ($\alpha = 0.1\,\%$), and `None` if no
# observation is suspect.

# %%
def find_blunder(A, y, p, sigma0_prior, k=3.29):
    ### BEGIN SOLUTION
    w = np.abs(normalized_residuals(A, y, p, sigma0_prior))
    i = int(np.argmax(w))
    return i if w[i] > k else None
    ### END SOLUTION


# %%
check("q5")

# %% tags=["instructor"]
# Instructor check (removed from the release): the solutions agree with photokit.lsq.
from photokit import lsq as _lsq

_rng = np.random.default_rng(0)
_A = np.column_stack([np.ones(12), np.arange(12.0)])
_y = 1 + 0.3 * np.arange(12.0) + 0.01 * _rng.normal(size=12)
_y[4] += 0.1
_res = _lsq.adjust_linear(_A, _y, np.full(12, 1e4))
assert np.allclose(normalized_residuals(_A, _y, np.full(12, 1e4), 1.0), _lsq.data_snooping(_res).w)
assert find_blunder(_A, _y, np.full(12, 1e4), 1.0) == 4

# %%
### BEGIN HIDDEN TESTS
assert abs(radius_step([78.54, 78.50, 78.58], 5.0) - 5.0) < 1e-3
### END HIDDEN TESTS
