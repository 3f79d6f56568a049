# %% [markdown]
# # Exercise 8 — CRO-BBA: the rig constraint, its Jacobian and the RRV
#
# This exercise goes with **chapters 7 and 8** (`chapters/07_matrix_calculus.md`,
# `chapters/08_cro_bba.md`) and the paper of Maset, Magri, Toschi and Fusiello (2020). Use numpy;
# `photokit.rotation.euler_to_matrix` and `photokit.rotation.euler_jacobian` (the 9×3 $\mathcal{D}R$
# in column-major vec) may be used. Poses are rows `g = [omega, phi, kappa, t1, t2, t3]` with
# $R = R(\kappa, e_3) R(\varphi, e_2) R(\omega, e_1)$, mapping object to camera: $x = f_P(RX + t)$.

# %%
import numpy as np

from photokit.grading import check
from photokit.rotation import euler_jacobian, euler_to_matrix

# %% [markdown]
# ## q1 — Composing a rig pose (1.5 points)
#
# The oblique image of an epoch has $G_\mu = G_\tau G_\nu$ (eq. 1). Write
# `compose_pose(R_tau, t_tau, R_nu, t_nu)` returning the tuple `(R_mu, t_mu)` for `(3, 3)` rotations
# and `(3,)` translations.

# %%
def compose_pose(R_tau, t_tau, R_nu, t_nu):
    ### BEGIN SOLUTION
    R_tau, R_nu = np.asarray(R_tau, float), np.asarray(R_nu, float)
    return R_tau @ R_nu, R_tau @ np.asarray(t_nu, float) + np.asarray(t_tau, float)
    ### END SOLUTION


# %%
check("q1")

# %% [markdown]
# ## q2 — Counting unknowns (2 points)
#
# A rig of `k` cameras flies `m` epochs over `n` tie points, every camera exposing at every epoch.
# Write `unknowns(k, m, n)` returning the tuple `(p_bba, p_cro)`: the number of unknowns of the
# classical bundle and of CRO-BBA (section 4 of the paper).

# %%
def unknowns(k, m, n):
    ### BEGIN SOLUTION
    return 6 * k * m + 3 * n, 6 * (m + k - 1) + 3 * n
    ### END SOLUTION


# %%
check("q2")

# %% [markdown]
# ## q3 — The block $J_D$ (4 points)
#
# The derivative of the projection of point `X` in the oblique image with respect to the relative
# orientation $g_\tau = [\alpha, \beta, \gamma, t_\tau]$ is (eq. 7)
#
# $$J_D = \mathcal{D}f_P(X')\,\big[((R_\nu X + t_\nu)^\top \otimes I_3)\,\mathcal{D}R_\tau \;\big|\; I_3\big],
# \qquad X' = R_\tau(R_\nu X + t_\nu) + t_\tau,$$
#
# with $\mathcal{D}f_P$ of eq. 22. Write `J_D(X, g_nu, g_tau)` for one point `(3,)` and two pose rows
# `(6,)`, returning the `(2, 6)` block. (Hint: `euler_jacobian(alpha, beta, gamma)` is the 9×3
# $\mathcal{D}R_\tau$; `np.kron` builds the Kronecker product.)

# %%
def J_D(X, g_nu, g_tau):
    ### BEGIN SOLUTION
    X, g_nu, g_tau = (np.asarray(a, float) for a in (X, g_nu, g_tau))
    R_nu = euler_to_matrix(*g_nu[:3])
    R_tau = euler_to_matrix(*g_tau[:3])
    P = R_nu @ X + g_nu[3:]
    Xp = R_tau @ P + g_tau[3:]
    x, y, z = Xp
    Dfp = np.array([[1 / z, 0, -x / z**2], [0, 1 / z, -y / z**2]])
    DR = euler_jacobian(*g_tau[:3])
    return Dfp @ np.hstack([np.kron(P[None, :], np.eye(3)) @ DR, np.eye(3)])
    ### END SOLUTION


# %%
check("q3")

# %% [markdown]
# ## q4 — The root of the reference variance (2 points)
#
# Write `rrv(v, p)` returning $\sqrt{v^\top v / (\ell - p)}$ (eq. 9) for the residual vector `v`
# (any shape; $\ell$ is the number of its entries) and `p` unknowns. Raise a `ValueError` when there
# are not more equations than unknowns.

# %%
def rrv(v, p):
    ### BEGIN SOLUTION
    v = np.asarray(v, float).ravel()
    if v.size <= p:
        raise ValueError(f"RRV needs more equations than unknowns (l = {v.size}, p = {p})")
    return float(np.sqrt(v @ v / (v.size - p)))
    ### END SOLUTION


# %%
check("q4")

# %% [markdown]
# ## q5 — Reading Fig. 4 (3 points)
#
# In the paper's block ($\ell \approx 2 \cdot 12\,000$ equations, $p_{bba} = 4500$,
# $p_{cro} = 2604$) the image noise is $\sigma = 1$ px. Write `expected_rms(sigma, l, p)` returning
# the RMS $\sqrt{E[v^\top v]/\ell}$ that least squares leaves, and `rms_ratio(l, p_bba, p_cro)`, the
# ratio of the expected RMS of CRO-BBA to that of BBA. (Which method over-fits? Compare Fig. 4a.)

# %%
def expected_rms(sigma, l, p):
    ### BEGIN SOLUTION
    return float(sigma * np.sqrt((l - p) / l))
    ### END SOLUTION


def rms_ratio(l, p_bba, p_cro):
    ### BEGIN SOLUTION
    return expected_rms(1.0, l, p_cro) / expected_rms(1.0, l, p_bba)
    ### END SOLUTION

# %%
check("q5")

# %% tags=["instructor"]
# Instructor check (removed from the release): the solution's J_D equals photokit's.
from photokit.rig import cro_blocks  # noqa: E402

_rng = np.random.default_rng(3)
_X = _rng.normal(size=3)
_gn = np.r_[0.1 * _rng.normal(size=3), 0.0, 0.0, 12.0]
_gt = np.r_[0.3, -0.2, 0.1, 0.1, -0.2, 0.05]
assert np.allclose(J_D(_X, _gn, _gt), cro_blocks(_X[None], _gn[None], _gt[None])["J_D"][0])
