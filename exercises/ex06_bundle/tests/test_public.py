"""Public tests of exercise 6 (shipped with the notebook; check("qN") runs them)."""

import numpy as np
import pytest

from photokit.grading import expect_array, expect_close, expect_equal

RNG = np.random.default_rng(61)


def _bundle_like(rng, n_cam=2, n_pt=3):
    A = rng.normal(size=(30, 6 * n_cam + 3 * n_pt))
    N = A.T @ A
    c = 6 * n_cam
    for p in range(n_pt):  # V block-diagonal, as in a bundle
        for q in range(n_pt):
            if p != q:
                N[c + 3 * p:c + 3 * p + 3, c + 3 * q:c + 3 * q + 3] = 0
    n = A.T @ rng.normal(size=30)
    Vb = np.stack([N[c + 3 * p:c + 3 * p + 3, c + 3 * p:c + 3 * p + 3] for p in range(n_pt)])
    return N, n, c, Vb


@pytest.mark.question("q1")
@pytest.mark.points(1)
def test_block_counts_slides(sub):
    expect_equal(tuple(sub.block_counts(4, 4, 6)), (48, 36, 12), name="block_counts(4, 4, 6)")


@pytest.mark.question("q2")
@pytest.mark.points(2)
def test_normal_blocks(sub):
    Jc, JX = RNG.normal(size=(3, 2, 6)), RNG.normal(size=(3, 2, 3))
    out = sub.normal_blocks(Jc, JX)
    assert isinstance(out, tuple) and len(out) == 3, "normal_blocks should return the tuple (U, W, V)"
    U, W, V = out
    expect_close(expect_array(U, shape=(3, 6, 6), name="U"), np.einsum("kai,kaj->kij", Jc, Jc), name="U")
    expect_close(expect_array(W, shape=(3, 6, 3), name="W"), np.einsum("kai,kaj->kij", Jc, JX), name="W")
    expect_close(expect_array(V, shape=(3, 3), name="V"), np.einsum("kai,kaj->ij", JX, JX), name="V")


@pytest.mark.question("q3")
@pytest.mark.points(2)
def test_reduced_system(sub):
    N, n, c, Vb = _bundle_like(RNG)
    out = sub.reduced_system(N[:c, :c], N[:c, c:], Vb, n[:c], n[c:])
    assert isinstance(out, tuple) and len(out) == 2, "reduced_system should return the tuple (Nbar, nbar)"
    S, b = out
    Vinv = np.linalg.inv(N[c:, c:])
    expect_close(expect_array(S, shape=(c, c), name="Nbar"), N[:c, :c] - N[:c, c:] @ Vinv @ N[c:, :c], name="Nbar")
    expect_close(expect_array(b, shape=(c,), name="nbar"), n[:c] - N[:c, c:] @ Vinv @ n[c:], name="nbar")


@pytest.mark.question("q4")
@pytest.mark.points(2)
def test_back_substitute_completes_the_full_solve(sub):
    N, n, c, Vb = _bundle_like(RNG)
    full = np.linalg.solve(N, n)
    dp = expect_array(sub.back_substitute(N[:c, c:], Vb, n[c:], full[:c]), shape=(3, 3), name="back_substitute")
    expect_close(dp.ravel(), full[c:], rtol=1e-8, atol=1e-10, name="dp")


@pytest.mark.question("q5")
@pytest.mark.points(1)
def test_sigma0_from_cost(sub):
    expect_close(sub.sigma0_from_cost(8.0, 16), 1.0, name="sigma0_from_cost(8, 16)")
