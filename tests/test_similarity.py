"""photokit.similarity: closed form, Helmert least squares (DeWitt 3DCONF), Procrustes, properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from photokit import similarity as sim
from photokit.datasets import load_json
from photokit.errors import DegenerateConfigurationError, TooFewPointsError
from photokit.rotation import euler_to_matrix, opk_to_matrix


@settings(max_examples=50)
@given(st.floats(0.01, 100), st.integers(0, 10_000))
def test_closed_form_exact_any_similarity(s, seed):
    rng = np.random.default_rng(seed)
    R = euler_to_matrix(*rng.uniform(-np.pi, np.pi, 3))
    T = rng.normal(size=3) * 100
    x = rng.normal(size=(6, 3))
    X = s * x @ R.T + T
    s2, R2, T2 = sim.similarity_closed_form(x, X)
    assert s2 == pytest.approx(s, rel=1e-10)
    np.testing.assert_allclose(R2, R, atol=1e-9)
    np.testing.assert_allclose(T2, T, atol=1e-7 * (1 + abs(T).max()))


def test_helmert_dewitt_3dconf():
    d = load_json("dewitt_3dconf_sample")["input"]
    cp = np.array(list(d["common_points_xarb_yarb_zarb_Xctrl_Yctrl_Zctrl"].values()))
    h = sim.helmert_3d(cp[:, :3], cp[:, 3:])
    assert h.redundancy == 11 and h.cov.shape == (7, 7)
    s, R, T = sim.similarity_closed_form(cp[:, :3], cp[:, 3:])
    assert h.s == pytest.approx(s, rel=1e-10)
    np.testing.assert_allclose(h.M.T, R, atol=1e-10)
    np.testing.assert_allclose(h.apply(cp[:, :3]) + h.residuals, cp[:, 3:], atol=1e-9)
    assert 0.05 < h.sigma0 < 1.0  # metres: the sample's control disagrees at the decimetre level
    new = h.apply(np.array(list(d["points_to_transform_xyz_arb"].values())))
    assert new.shape == (5, 3)
    assert "r = 11" in str(h)


def test_helmert_precision_is_honest():
    rng = np.random.default_rng(4)
    x = rng.uniform(-100, 100, (8, 3))
    M = opk_to_matrix(0.1, -0.2, 0.3)
    X = 1.5 * x @ M + [10.0, 20.0, 30.0]
    est, cov = [], None
    for _ in range(300):
        h = sim.helmert_3d(x, X + 0.01 * rng.normal(size=X.shape), weights=np.full(8, 1e4))
        est.append([h.s, h.omega, h.phi, h.kappa, *h.T])
        cov = h.adjustment.Qxx
    ratio = np.array(est).std(axis=0) / np.sqrt(np.diag(cov))
    assert np.all((0.8 < ratio) & (ratio < 1.2)), ratio


def test_procrustes():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(10, 3))
    X = 3.0 * x @ euler_to_matrix(0.3, 0.2, 0.1).T + 1.0
    p = sim.procrustes(x, X)
    assert p.rms < 1e-12 and p.s == pytest.approx(3.0)
    X2 = X + 0.01 * rng.normal(size=X.shape)
    assert 0.005 < sim.procrustes(x, X2).rms < 0.02


def test_bad_inputs():
    with pytest.raises(TooFewPointsError):
        sim.helmert_3d(np.zeros((2, 3)), np.zeros((2, 3)))
    line = np.column_stack([np.arange(4.0), np.arange(4.0), np.arange(4.0)])
    with pytest.raises(DegenerateConfigurationError, match="collinear"):
        sim.similarity_closed_form(line, line)
