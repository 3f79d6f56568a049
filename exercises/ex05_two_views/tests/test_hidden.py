"""Hidden tests of exercise 5 (never shipped)."""

import numpy as np
import pytest

from photokit import similarity as sim
from photokit import triangulation as tr
from photokit import twoview as tv
from photokit.datasets import load_json, load_merton
from photokit.grading import expect_close


@pytest.mark.question("q1")
@pytest.mark.points(1)
def test_essential_is_rank_two_hidden(sub):
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    E = np.asarray(sub.essential_from_pose(R, [0.0, 3.0, 4.0]), float)
    s = np.linalg.svd(E, compute_uv=False)
    expect_close(s, [5.0, 5.0, 0.0], atol=1e-12, name="singular values of E")


@pytest.mark.question("q2")
@pytest.mark.points(1)
def test_epipolar_residuals_merton_hidden(sub):
    m = load_merton()
    both = (m["index"][:, 0] >= 0) & (m["index"][:, 1] >= 0)
    u1, u2 = m["corners"][0][m["index"][both, 0]], m["corners"][1][m["index"][both, 1]]
    F = tv.fundamental_8pt(u1, u2)
    h1, h2 = np.c_[u1, np.ones(len(u1))], np.c_[u2, np.ones(len(u2))]
    expect_close(sub.epipolar_residuals(F, u1, u2), np.sum((h2 @ F) * h1, axis=1), atol=1e-12,
                 name="epipolar_residuals on Merton College")


@pytest.mark.question("q3")
@pytest.mark.points(2)
def test_triangulate_merton_hidden(sub):
    m = load_merton()
    both = (m["index"][:, 0] >= 0) & (m["index"][:, 1] >= 0)
    u1, u2 = m["corners"][0][m["index"][both, 0]][:40], m["corners"][1][m["index"][both, 1]][:40]
    ref = tr.triangulate_linear([m["P"][0], m["P"][1]], [u1, u2])
    expect_close(sub.triangulate_two(m["P"][0], m["P"][1], u1, u2), ref, atol=1e-3, name="triangulate_two (Merton)")


@pytest.mark.question("q4")
@pytest.mark.points(1)
def test_parallax_dewitt_hidden(sub):
    d = load_json("dewitt_relor_sample")["input"]
    xl, yl, xr, _ = d["points_xl_yl_xr_yr"]["d"]
    b = 91.9825
    p = xl - xr
    expect_close(sub.parallax_point(xl, yl, xr, d["f_mm"], b), [b * xl / p, b * yl / p, d["f_mm"] * (1 - b / p)],
                 name="parallax_point on point d")


@pytest.mark.question("q5")
@pytest.mark.points(2)
def test_helmert_apply_dewitt_hidden(sub):
    d = load_json("dewitt_3dconf_sample")["input"]
    cp = np.array(list(d["common_points_xarb_yarb_zarb_Xctrl_Yctrl_Zctrl"].values()))
    h = sim.helmert_3d(cp[:, :3], cp[:, 3:])
    pts = np.array(list(d["points_to_transform_xyz_arb"].values()))
    expect_close(sub.helmert_apply(h.s, h.omega, h.phi, h.kappa, h.T, pts), h.apply(pts), name="helmert_apply (3DCONF)")
