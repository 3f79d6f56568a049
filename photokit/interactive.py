"""Interactive figures for JupyterLab (``make lab``): ipywidgets sliders on an ipympl canvas.

Every explorer is a pure drawing function plus a widget around it. The book calls the drawing
function once for its static figure; the widget calls it again whenever a control moves, on an
ipympl canvas made for that one figure (the notebook's matplotlib backend is left alone, so the
other figures of a chapter stay inline images).

* :func:`draw_footprint` / :func:`footprint_explorer` -- the ground footprint of a photo under
  omega, phi, kappa (chapter 01);
* :func:`draw_distortion` / :func:`distortion_explorer` -- Brown's distortion field under
  ``k1, k2, p1, p2`` (chapter 02);
* :func:`draw_datum` / :func:`datum_explorer` -- the datum of a free network: Levenberg-Marquardt
  damping against inner constraints (chapter 06).

ipywidgets and ipympl are optional (``pip install "photokit-textbook[lab]"``); the drawing
functions need matplotlib only.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .camera import Distortion, InteriorOrientation
from .rotation import opk_to_matrix

__all__ = ["footprint", "draw_footprint", "footprint_explorer", "draw_distortion", "distortion_explorer",
           "levelling_network", "damped_solution", "draw_datum", "datum_explorer", "explorer"]


# -- the ground footprint of a photo (chapter 01) ----------------------------------------------------
def footprint(omega: float, phi: float, kappa: float, *, c: float = 153.0, format_size=(230.0, 230.0),
              X0=(0.0, 0.0, 1500.0), Z: float = 0.0, n_edge: int = 20) -> np.ndarray:
    """Ground points ``(k, 2)`` where the rays through the edge of the image meet the plane ``Z``.

    Angles in radians (Wolf's ``M``, object -> image), ``c`` and the format in mm, ``X0`` in m. A ray
    that does not descend to the plane (at or above the horizon) gives ``nan``.
    """
    w, h = (v / 2 for v in format_size)
    s = np.linspace(-1.0, 1.0, n_edge, endpoint=False)
    edge = np.concatenate([np.c_[s * w, np.full_like(s, -h)], np.c_[np.full_like(s, w), s * h],
                           np.c_[-s * w, np.full_like(s, h)], np.c_[np.full_like(s, -w), -s * h]])
    rays = np.c_[edge, np.full(len(edge), -c)] @ opk_to_matrix(omega, phi, kappa)  # rows: M' d
    X0 = np.asarray(X0, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (Z - X0[2]) / rays[:, 2]
    t[~(t > 0)] = np.nan
    return X0[:2] + t[:, None] * rays[:, :2]


def draw_footprint(ax, omega_deg: float = 0.0, phi_deg: float = 0.0, kappa_deg: float = 0.0, *,
                   c: float = 153.0, format_size=(230.0, 230.0), H: float = 1500.0, extent: float = 4000.0):
    """Draw the footprint of a photo at height ``H`` under ``omega, phi, kappa`` (degrees), seen from above."""
    ax.clear()
    vertical = footprint(0.0, 0.0, 0.0, c=c, format_size=format_size, X0=(0, 0, H))
    tilted = footprint(*np.deg2rad([omega_deg, phi_deg, kappa_deg]), c=c, format_size=format_size, X0=(0, 0, H))
    ax.fill(*vertical.T, color="0.85", label="vertical photo")
    ok = np.isfinite(tilted[:, 0])
    if ok.all():
        ax.fill(*tilted.T, facecolor="tab:blue", alpha=0.35, edgecolor="tab:blue", label="tilted photo")
        ax.plot(*tilted[0], "o", color="tab:orange", label="image corner (-x, -y)")
    else:
        ax.plot(*tilted[ok].T, ".", color="tab:blue", ms=2, label="tilted photo (part of it sees the sky)")
    ax.plot(0, 0, "k+", ms=12, label="nadir point")
    ax.set_xlim(-extent, extent)
    ax.set_ylim(-extent, extent)
    ax.set_aspect("equal")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_title(f"omega, phi, kappa = {omega_deg:.0f}, {phi_deg:.0f}, {kappa_deg:.0f} deg, H = {H:.0f} m")
    ax.legend(loc="upper left", fontsize=8)
    area = _area(tilted) if ok.all() else np.inf
    return {"area_ratio": area / _area(vertical)}


def _area(poly: np.ndarray) -> float:
    x, y = poly.T
    return 0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1)))


# -- the distortion field (chapter 02) ---------------------------------------------------------------
def draw_distortion(ax, k1: float = -2e-5, k2: float = 0.0, p1: float = 0.0, p2: float = 0.0, *, c: float = 35.0,
                    format_size=(36.0, 24.0), n: int = 15):
    """Quiver plot of Brown's forward distortion (``k`` in mm^-2, mm^-4; ``p`` in mm^-1) over the format."""
    from .plot import plot_distortion_field

    ax.clear()
    io = InteriorOrientation(c=c, distortion=Distortion(k1=k1, k2=k2, p1=p1, p2=p2, model="forward"))
    q, factor = plot_distortion_field(ax, io, format_size, n=n)
    ax.set_title(f"k1 = {k1:.1e}, k2 = {k2:.1e}, p1 = {p1:.1e}, p2 = {p2:.1e} (arrows x {factor:.1f})", fontsize=9)
    return {"quiver": q, "factor": factor}


# -- the datum of a free network (chapter 06) ---------------------------------------------------------
def levelling_network(n: int = 8, *, seed: int = 6, sigma: float = 0.002):
    """A closed levelling loop with diagonals: ``(A, y, truth)`` for height differences between ``n`` points.

    The heights are determined only up to a common shift: ``A`` has the datum defect 1 (its columns sum
    to zero), the one-dimensional twin of the bundle's seven.
    """
    rng = np.random.default_rng(seed)
    truth = np.cumsum(rng.uniform(-3.0, 3.0, n)) + 100.0
    pairs = [(i, (i + 1) % n) for i in range(n)] + [(i, i + n // 2) for i in range(n // 2)]
    A = np.zeros((len(pairs), n))
    for k, (i, j) in enumerate(pairs):
        A[k, i], A[k, j] = -1.0, 1.0
    y = A @ truth + sigma * rng.normal(size=len(pairs))
    return A, y, truth


def damped_solution(A, y, x0, lam: float) -> np.ndarray:
    """One damped Gauss-Newton (Levenberg-Marquardt) step from ``x0``: ``x0 + (A'A + lam I)^-1 A'(y - A x0)``."""
    A, y, x0 = (np.asarray(a, float) for a in (A, y, x0))
    N = A.T @ A
    return x0 + np.linalg.solve(N + lam * np.eye(len(x0)), A.T @ (y - A @ x0))


def draw_datum(ax, log10_lambda: float = -3.0, *, network=None, start_offset: float = 5.0):
    """Heights of a free levelling network in three datums: LM damping ``lambda``, inner constraints
    (the minimum-norm correction), and the first point held fixed, all from the same approximate values.

    Returns the heights and the differences: the damped solution tends to the inner-constraint one as
    ``lambda -> 0``; every datum gives the same height *differences*.
    """
    A, y, truth = network if network is not None else levelling_network()
    x0 = truth + start_offset + np.linspace(-0.3, 0.3, len(truth))  # approximate heights, shifted
    lam = 10.0 ** log10_lambda
    damped = damped_solution(A, y, x0, lam)
    inner = x0 + np.linalg.pinv(A) @ (y - A @ x0)  # minimum-norm correction: the inner-constraint datum
    # point 0 held at its approximate height: the remaining heights by ordinary least squares
    fixed = np.r_[x0[0], np.linalg.lstsq(A[:, 1:], y - A[:, 0] * x0[0], rcond=None)[0]]
    ax.clear()
    k = np.arange(len(truth))
    ax.plot(k, x0 - truth, "s", color="0.6", label="approximate values")
    ax.plot(k, inner - truth, "o-", color="tab:green", label="inner constraints (minimum norm)")
    ax.plot(k, fixed - truth, "^-", color="tab:red", label="point 0 fixed")
    ax.plot(k, damped - truth, "x--", color="tab:blue", ms=9, label=f"LM damping, lambda = {lam:.0e}")
    ax.set_xlabel("point")
    ax.set_ylabel("adjusted height - truth [m]")
    ax.set_title("a free levelling network: the datum decides the level, not the shape", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    diff = lambda h: A @ h  # noqa: E731
    return {"damped": damped, "inner": inner, "fixed": fixed,
            "damped_minus_inner": float(np.abs(damped - inner).max()),
            "shape_difference": float(np.abs(diff(inner) - diff(fixed)).max())}  # inner vs fixed datum


# -- the widgets --------------------------------------------------------------------------------------
def explorer(draw: Callable, controls: dict, *, figsize=(6.0, 4.5)):
    """An ipywidgets box: ``controls`` (name -> widget) above an ipympl canvas that ``draw(ax, **values)``
    redraws whenever a control moves. The notebook's own matplotlib backend is not changed."""
    import ipywidgets as widgets
    import matplotlib
    from matplotlib.figure import Figure

    previous = matplotlib.get_backend()
    from ipympl.backend_nbagg import new_figure_manager_given_figure  # its first import switches the backend

    if matplotlib.get_backend() != previous:  # keep the notebook's backend: other figures stay inline
        _restore_backend(previous)

    fig = Figure(figsize=figsize, layout="constrained")
    manager = new_figure_manager_given_figure(id(fig), fig)
    canvas = manager.canvas
    canvas.header_visible = False
    ax = fig.add_subplot()

    def update(_change=None):
        draw(ax, **{name: w.value for name, w in controls.items()})
        canvas.draw_idle()

    for w in controls.values():
        w.observe(update, names="value")
    update()
    box = widgets.VBox([widgets.HBox(list(controls.values())), canvas])
    box.figure, box.update = fig, update
    return box


def _restore_backend(backend: str) -> None:
    """Switch back to ``backend``; the inline backend through IPython, which also restores its PNG output."""
    import matplotlib

    try:
        from IPython import get_ipython
    except ImportError:  # pragma: no cover - ipympl needs IPython
        get_ipython = None
    shell = get_ipython() if get_ipython else None
    if shell is not None and "inline" in backend:
        shell.run_line_magic("matplotlib", "inline")
    else:
        matplotlib.use(backend)


def _slider(desc, lo, hi, step, value, fmt=None):
    import ipywidgets as widgets

    kw = {"readout_format": fmt} if fmt else {}
    return widgets.FloatSlider(value=value, min=lo, max=hi, step=step, description=desc, continuous_update=True,
                               **kw)


def footprint_explorer(**kw):
    """Sliders for omega, phi, kappa (degrees) over the footprint of a photo (chapter 01)."""
    return explorer(lambda ax, **v: draw_footprint(ax, **v, **kw),
                    {"omega_deg": _slider("omega", -40, 40, 1, 10), "phi_deg": _slider("phi", -40, 40, 1, -5),
                     "kappa_deg": _slider("kappa", -180, 180, 5, 30)})


def distortion_explorer(**kw):
    """Sliders for k1, k2, p1, p2 over Brown's distortion field of a 35 mm lens (chapter 02)."""
    return explorer(lambda ax, **v: draw_distortion(ax, **v, **kw),
                    {"k1": _slider("k1", -2e-4, 2e-4, 5e-6, -5e-5, ".1e"),
                     "k2": _slider("k2", -2e-7, 2e-7, 5e-9, 0.0, ".1e"),
                     "p1": _slider("p1", -1e-4, 1e-4, 5e-6, 0.0, ".1e"),
                     "p2": _slider("p2", -1e-4, 1e-4, 5e-6, 0.0, ".1e")}, figsize=(6.5, 4.5))


def datum_explorer(**kw):
    """A slider for log10 of the Levenberg-Marquardt damping of a free network (chapter 06)."""
    network = levelling_network()
    return explorer(lambda ax, **v: draw_datum(ax, **v, network=network, **kw),
                    {"log10_lambda": _slider("log10 lambda", -6, 3, 0.25, 0.0)}, figsize=(6.5, 4.0))
