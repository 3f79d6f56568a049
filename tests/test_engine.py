"""The adjustment engine: one minimiser, honest termination, and every failure mode named.

Each test here is a way an adjustment used to *say* more than it reached (issue: "One adjustment
engine, honest about what it reached"); each now fails loudly or reports ``converged=False``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from photokit import lsq
from photokit.bundle import CollinearityModel, Problem, SelfCalibrationModel, solve, solve_robust
from photokit.engine import DenseProblem, SolverOptions, Termination, irls, iterative_rejection, minimise
from photokit.errors import (
    AdjustmentWarning,
    ConvergenceError,
    DatumDefectError,
    DegenerateConfigurationError,
    ShapeError,
    TooFewPointsError,
)

from .test_bundle import _block, _problem


# ----------------------------------------------------------------------------- options
def test_options_refuse_typos_with_the_closest_name():
    with pytest.raises(ShapeError, match="did you mean 'marquardt'"):
        SolverOptions(damping="marquard")
    with pytest.raises(ShapeError, match="did you mean 'lm'"):
        SolverOptions(method="ml")
    with pytest.raises(ShapeError, match="unknown solver option 'max_iters'.*did you mean 'max_iter'"):
        SolverOptions.from_kwargs(max_iters=3)
    for bad in ({"ftol": -1.0}, {"xtol": float("nan")}, {"max_iter": 0}, {"lambda0": 0.0}, {"on_failure": "warn"}):
        with pytest.raises(ShapeError):
            SolverOptions(**bad)
    t = np.arange(5.0)
    with pytest.raises(ShapeError, match="marquardt"):
        lsq.adjust_nonlinear(lambda x: x[0] * t, [1.0], t, damping="marquard")


def test_one_cost_definition_everywhere():
    """``0.5 v'Pv`` in the dense adjustment, the bundle, and their histories."""
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 20)
    y = 2 * np.exp(0.7 * t) + 0.01 * rng.normal(size=t.size)
    P = np.full(t.size, 4.0)
    res = lsq.adjust_nonlinear(lambda x: x[0] * np.exp(x[1] * t), [1.0, 0.0], y, P)
    assert res.summary.final_cost == pytest.approx(0.5 * res.vtpv, rel=1e-12)
    assert res.history[-1]["cost"] == pytest.approx(0.5 * res.vtpv, rel=1e-12)
    poses, X, ci, pi, obs = _block(rng, noise=0.002)
    p = _problem(poses, X, ci, pi, obs, rng, fixed_points=np.ones(len(X), bool), sigma=0.002)
    p = p.replace(points=X)
    r = solve(p)
    uv, _, _ = p.evaluate(r.cameras, r.points, jacobians=False)
    v = (p.obs - uv) / p.sigma[:, None]
    assert r.final_cost == pytest.approx(0.5 * np.sum(v * v), rel=1e-12)
    assert r.sigma0 == pytest.approx(np.sqrt(np.sum(v * v) / r.redundancy), rel=1e-12)


# ----------------------------------------------------------------------------- converged means stationary
def test_termination_reasons_are_named():
    t = np.linspace(0, 2, 30)
    y = 3 * np.exp(-1.3 * t) + 0.01 * np.sin(7 * t)
    f = lambda x: x[0] * np.exp(x[1] * t)  # noqa: E731
    res = lsq.adjust_nonlinear(f, [1.0, -1.0], y)
    assert res.converged and res.termination in (Termination.FUNCTION_TOLERANCE, Termination.PARAMETER_TOLERANCE,
                                                 Termination.GRADIENT_TOLERANCE)
    assert res.summary.stationarity**2 <= 1e-10
    capped = lsq.adjust_nonlinear(f, [1.0, -1.0], y, max_iter=1, on_failure="return")
    assert not capped.converged and capped.termination is Termination.ITERATION_CAP
    assert "Raise max_iter" in capped.message and "not stationary" in capped.message
    with pytest.raises(ConvergenceError, match="iteration cap"):
        lsq.adjust_nonlinear(f, [1.0, -1.0], y, max_iter=1)
    exact = lsq.adjust_nonlinear(f, [1.0, -1.0], 3 * np.exp(-1.3 * t))
    assert exact.converged and exact.termination is Termination.ZERO_RESIDUAL
    np.testing.assert_allclose(exact.x, [3, -1.3], rtol=1e-12)


def test_a_plateau_is_not_convergence():
    """BoxBOD-like: ``b1 (1 - exp(-b2 x))`` from a start where the exponential is saturated.  The
    damped steps are tiny and the cost hardly moves, but the Gauss-Newton model still promises a large
    decrease: the engine must not call it converged."""
    x = np.array([1.0, 2, 3, 5, 7, 10])
    y = np.array([109.0, 149, 149, 191, 213, 224])
    f = lambda b: b[0] * (1 - np.exp(-b[1] * x))  # noqa: E731
    res = lsq.adjust_nonlinear(f, [1.0, 1.0], y, max_iter=30, on_failure="return", ftol=1e-3, xtol=1e-3)
    if res.converged:  # if it escaped the plateau it must be at the certified minimum
        np.testing.assert_allclose(res.x, [213.80940889, 0.54723748542], rtol=1e-5)
    else:
        assert res.summary.stationarity**2 > 1e-3 and "not stationary" in res.message
        with pytest.raises(ConvergenceError, match="not stationary"):
            lsq.adjust_nonlinear(f, [1.0, 1.0], y, max_iter=30, ftol=1e-3, xtol=1e-3)


def test_stalled_damped_crawl_is_reported_not_converged():
    """A function tolerance loose enough to trigger on a crawl: the engine goes on (loosening the
    damping) and reports convergence only at a stationary point."""
    t = np.linspace(0, 1, 40)
    y = 5 * np.exp(3 * t) / (1 + np.exp(3 * t))
    f = lambda b: b[0] * np.exp(b[1] * t) / (1 + np.exp(b[1] * t))  # noqa: E731
    res = lsq.adjust_nonlinear(f, [1.0, 0.1], y, ftol=1e-4, lambda0=1e3, on_failure="return", max_iter=500)
    assert res.converged == bool(res.summary.stationarity**2 <= 1e-4)
    if res.converged:
        np.testing.assert_allclose(res.x, [5, 3], rtol=1e-2)


def test_minimise_is_the_loop_of_lsq():
    t = np.linspace(0, 1, 15)
    y = 1.5 * t**2 + 0.3
    fun = lambda x: x[0] * t**2 + x[1]  # noqa: E731
    x, lin, summary = minimise(DenseProblem(fun, y, np.ones(t.size)), np.zeros(2), SolverOptions(method="gn"))
    res = lsq.adjust_nonlinear(fun, np.zeros(2), y, method="gn")
    np.testing.assert_array_equal(x, res.x)
    assert summary.iterations == res.iterations and summary.converged


# ----------------------------------------------------------------------------- bundle failure modes
def _fixed_block(model="collinearity"):
    rng = np.random.default_rng(3)
    poses, X, ci, pi, obs = _block(rng, noise=0.002)
    p = _problem(poses, X, ci, pi, obs, rng, fixed_points=np.ones(len(X), bool), sigma=0.002)
    p = p.replace(points=X)
    if model == "selfcal":
        sh = np.array([[100.0, 0, 0, 1, 0, 0, 0, 0, 0, 0]])
        p = Problem(model=SelfCalibrationModel(model="forward"), cameras=p.cameras, points=X, cam_idx=ci,
                    pt_idx=pi, obs=obs, sigma=0.002, fixed_points=np.ones(len(X), bool), shared=sh,
                    fixed_shared=np.ones((1, 10), bool))
    return p, obs, X, ci, pi


def test_a_block_with_every_point_fixed_equals_per_image_resection():
    from photokit.resection import resect
    from photokit.rotation import opk_to_matrix

    p, obs, X, ci, pi = _fixed_block()
    r = solve(p, method="gn")
    assert r.converged and r.redundancy == 2 * p.n_obs - 6 * len(p.cameras)
    for i in range(len(p.cameras)):
        m = ci == i
        rs = resect(obs[m], X[pi[m]], 100.0, initial=p.cameras[i])
        np.testing.assert_allclose(r.cameras[i, 3:], rs.X0, atol=1e-6)
        np.testing.assert_allclose(opk_to_matrix(*r.cameras[i, :3]), rs.M, atol=1e-9)
    for method in ("lm", "gn-armijo"):
        assert solve(p, method=method).converged
    # the same with a self-calibration model (its interior orientation fixed): observations made by
    # the model itself at the true poses are recovered from the perturbed start
    ps, *_ = _fixed_block("selfcal")
    rng = np.random.default_rng(8)
    truth = ps.cameras + np.r_[[0.01] * 3, [5.0] * 3] * rng.normal(size=ps.cameras.shape)
    uv, _, _ = ps.evaluate(truth, ps.points, jacobians=False)
    rs = solve(ps.replace(obs=uv))
    assert rs.converged
    np.testing.assert_allclose(rs.cameras, truth, atol=1e-7)


def test_undetermined_unknowns_are_refused_before_solving():
    rng = np.random.default_rng(4)
    poses, X, ci, pi, obs = _block(rng, noise=0.0)
    fixed = np.zeros(len(X), bool)
    fixed[:8] = True
    base = _problem(poses, X, ci, pi, obs, rng, fixed_points=fixed)
    # an image with no observation
    cams = np.vstack([base.cameras, base.cameras[:1]])
    with pytest.raises(ShapeError, match="fixed_params must be"):
        base.replace(cameras=cams)
    with pytest.raises(DegenerateConfigurationError, match="image 8.*no observation"):
        solve(base.replace(cameras=cams, fixed_params=None))
    # ... is fine when its parameters are fixed
    fp = np.zeros(cams.shape, bool)
    fp[-1] = True
    assert solve(base.replace(cameras=cams, fixed_params=fp), max_iter=3).iterations >= 1
    # a free point seen once
    keep = np.ones(base.n_obs, bool)
    j = int(np.flatnonzero(~fixed)[0])
    keep[np.flatnonzero(base.pt_idx == j)[1:]] = False
    one = base.replace(cam_idx=base.cam_idx[keep], pt_idx=base.pt_idx[keep], obs=base.obs[keep],
                       sigma=base.sigma[keep])
    with pytest.raises(DegenerateConfigurationError, match="seen in one image only.*point"):
        solve(one)
    # more unknowns than equations
    tiny = Problem(model=CollinearityModel(c=[100.0], xp=[0.0], yp=[0.0]), cameras=base.cameras[:2],
                   points=base.points[:2], cam_idx=[0, 1, 0, 1], pt_idx=[0, 0, 1, 1], obs=base.obs[:4])
    with pytest.raises((TooFewPointsError, DegenerateConfigurationError)):
        solve(tiny)
    for s in (0.0, -1.0, np.nan):
        with pytest.raises(ShapeError, match="sigma"):
            base.replace(sigma=s)


def test_datum_defect_still_named_without_damping():
    rng = np.random.default_rng(5)
    poses, X, ci, pi, obs = _block(rng, noise=0.0)
    p = _problem(poses, X, ci, pi, obs, rng)
    with pytest.raises(DatumDefectError, match="Choose a datum"):
        solve(p, method="gn")


def test_robust_and_snooping_say_when_they_stopped_at_their_cap():
    rng = np.random.default_rng(6)
    poses, X, ci, pi, obs = _block(rng, noise=0.002)
    fixed = np.zeros(len(X), bool)
    fixed[::5] = True
    counts = np.bincount(pi, minlength=len(X))
    well = np.flatnonzero((counts[pi] >= 4) & ~fixed[pi])  # blunders where snooping can localise them
    planted = [int(well[3]), int(well[len(well) // 2]), int(well[-3])]
    obs = obs.copy()
    obs[planted] += 0.05
    p = _problem(poses, X, ci, pi, obs, rng, fixed_points=fixed, sigma=0.002)
    pts = p.points.copy()
    pts[fixed] = X[fixed]  # error-free control at its true position
    p = p.replace(points=pts)
    with pytest.raises(ShapeError, match="positive"):
        solve_robust(p, k=-1)
    with pytest.raises(ShapeError, match="huber"):
        solve_robust(p, loss="tukey")
    with pytest.warns(AdjustmentWarning, match="cap of 1 reweighting"):
        rb = solve_robust(p, max_outer=1, tol=1e-12)
    assert not rb.converged and "NOT settled" in str(rb)
    from photokit.bundle import snoop_bundle

    with pytest.warns(AdjustmentWarning, match="cap of 1 rejection"):
        _, _, rej = snoop_bundle(p, max_reject=1)
    assert len(rej) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error", AdjustmentWarning)
        _, _, rej = snoop_bundle(p)
    assert set(rej) >= set(planted)


def test_generic_irls_and_rejection_validate_their_arguments():
    with pytest.raises(ShapeError):
        irls(lambda w, prev: None, lambda r: np.zeros(3), 3, max_iter=0)
    with pytest.raises(ShapeError):
        iterative_rejection(lambda k, prev: None, lambda r, k: [], 3, max_reject=-1)
    out = iterative_rejection(lambda k, prev: int(k.sum()), lambda r, k: [] if r < 3 else [0], 3, max_reject=5)
    assert out.complete and out.rejected == [0] and out.result == 2


def test_cli_adjust_exit_codes(tmp_path, capsys):
    from photokit.cli import main

    assert main(["adjust", str(tmp_path / "missing.txt")]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.txt"
    bad.write_text("not a BAL file\n")
    assert main(["adjust", str(bad)]) == 2


# ----------------------------------------------------------------------------- properties
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as hs  # noqa: E402


@settings(max_examples=25, deadline=None)
@given(hs.floats(-6, 6), hs.floats(-6, 6), hs.floats(-4, 4), hs.integers(0, 10_000))
def test_stationarity_and_convergence_do_not_depend_on_units(log_d0, log_d1, log_w, seed):
    """Reparametrise the unknowns (x = D z) and rescale the observations (y -> w y): the engine's
    stationarity, its verdict and its solution (mapped back) are the same."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2, 25)
    y = 2.0 * np.exp(-0.8 * t) + 0.3 + 0.01 * rng.normal(size=t.size)
    f = lambda x: x[0] * np.exp(x[1] * t) + x[2]  # noqa: E731
    J = lambda x: np.column_stack([np.exp(x[1] * t), x[0] * t * np.exp(x[1] * t), np.ones_like(t)])  # noqa: E731
    d = np.array([10.0**log_d0, 10.0**log_d1, 1.0])
    w = 10.0**log_w
    x0 = np.array([1.0, -0.5, 0.0])
    a = lsq.adjust_nonlinear(f, x0, y, jac=J, on_failure="return")
    b = lsq.adjust_nonlinear(lambda z: w * f(d * z), x0 / d, w * y, jac=lambda z: w * J(d * z) * d,
                             on_failure="return")
    assert a.converged and b.converged
    np.testing.assert_allclose(d * b.x, a.x, rtol=1e-6, atol=1e-9)
    assert b.summary.final_cost == pytest.approx(w**2 * a.summary.final_cost, rel=1e-8)
    # the stationarity at the same point is the same number in both units
    pa = DenseProblem(f, y, np.ones(t.size), J)
    pb = DenseProblem(lambda z: w * f(d * z), w * y, np.ones(t.size), lambda z: w * J(d * z) * d)
    xs = a.x + 0.01
    assert pb.linearise(xs / d).stationarity() == pytest.approx(pa.linearise(xs).stationarity(), rel=1e-6)
