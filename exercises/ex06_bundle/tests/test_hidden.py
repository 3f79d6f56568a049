"""Hidden tests of exercise 6 (never shipped)."""

import numpy as np
import pytest

from photokit.grading import expect_close, expect_equal, reference


@reference
def strasbourg():
    """The Strasbourg block: the normals of its cameras and first 40 points after three iterations (N, n), and
    its adjustment (sigma0, final cost, redundancy).  Computed by the grader while the notebook starts, and
    cached (photokit.grading.reference)."""
    from photokit.bundle import design_matrix, solve
    from photokit.datasets import path
    from photokit.io import read_dbat

    p = read_dbat(path("dbat_sxb")).problem
    r = solve(p, max_iter=3)
    A = design_matrix(p, r.cameras, r.points)[:, :].toarray()
    keep = np.r_[np.arange(30), 30 + np.arange(3 * 40)]  # the cameras and the first 40 points
    rows = np.flatnonzero(np.abs(A[:, 30 + 3 * 40:]).sum(axis=1) == 0)
    Asub = A[np.ix_(rows, keep)]
    N = Asub.T @ Asub + 1e-6 * np.eye(len(keep))
    n = Asub.T @ np.ones(len(rows))
    full = solve(p)
    return {"N": N, "n": n, "sigma0": full.sigma0, "cost": full.final_cost, "redundancy": full.redundancy}


@pytest.mark.question("q1")
@pytest.mark.points(1)
def test_block_counts_other_block_hidden(sub):
    expect_equal(tuple(sub.block_counts(80, 700, 30)), (4800, 2580, 2220), name="block_counts(80, 700, 30)")


@pytest.mark.question("q2")
@pytest.mark.points(1)
def test_normal_blocks_single_ray_hidden(sub):
    rng = np.random.default_rng(7)
    Jc, JX = rng.normal(size=(1, 2, 6)), rng.normal(size=(1, 2, 3))
    U, W, V = sub.normal_blocks(Jc, JX)
    expect_close(np.asarray(V), JX[0].T @ JX[0], name="V of a single ray")
    assert np.linalg.matrix_rank(np.asarray(V)) == 2, "one ray determines only two directions of the point"


@pytest.mark.question("q3")
@pytest.mark.points(2)
def test_reduced_system_strasbourg_hidden(sub):
    ref = strasbourg()
    N, n = ref["N"], ref["n"]
    Vb = np.stack([N[30 + 3 * k:33 + 3 * k, 30 + 3 * k:33 + 3 * k] for k in range(40)])
    S, b = sub.reduced_system(N[:30, :30], N[:30, 30:], Vb, n[:30], n[30:])
    Vinv = np.linalg.inv(N[30:, 30:])
    S_ref = N[:30, :30] - N[:30, 30:] @ Vinv @ N[30:, :30]
    scale = np.abs(S_ref).max()
    expect_close(np.asarray(S) / scale, S_ref / scale, rtol=1e-7, atol=1e-9, name="Nbar of the Strasbourg block")
    b_ref = n[:30] - N[:30, 30:] @ Vinv @ n[30:]
    expect_close(np.asarray(b) / np.abs(b_ref).max(), b_ref / np.abs(b_ref).max(), rtol=1e-7, atol=1e-9,
                 name="nbar of the Strasbourg block")


@pytest.mark.question("q4")
@pytest.mark.points(1)
def test_back_substitute_zero_camera_update_hidden(sub):
    rng = np.random.default_rng(8)
    Vb = np.stack([np.eye(3) * (k + 2) for k in range(4)])
    np_ = rng.normal(size=12)
    dp = sub.back_substitute(np.zeros((6, 12)), Vb, np_, np.zeros(6))
    expect_close(np.asarray(dp), (np_.reshape(4, 3) / np.arange(2, 6)[:, None]), name="dp with dc = 0")


@pytest.mark.question("q5")
@pytest.mark.points(1)
def test_sigma0_matches_photokit_hidden(sub):
    ref = strasbourg()
    expect_close(sub.sigma0_from_cost(ref["cost"], ref["redundancy"]), ref["sigma0"],
                 name="sigma0 of the Strasbourg block")
