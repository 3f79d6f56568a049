"""photokit.interactive: the drawing functions behind the widgets, and the widgets themselves."""

from __future__ import annotations

import numpy as np
import pytest

from photokit import interactive as it


def test_vertical_footprint_is_the_scaled_format():
    g = it.footprint(0.0, 0.0, 0.0, c=153.0, format_size=(230.0, 230.0), X0=(10.0, 20.0, 1500.0))
    half = 115.0 * 1500.0 / 153.0
    assert np.allclose(np.abs(g - [10.0, 20.0]).max(axis=0), half)


def test_tilt_enlarges_the_footprint_and_the_horizon_breaks_it():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    assert it.draw_footprint(ax, 0, 0, 0)["area_ratio"] == pytest.approx(1.0)
    assert it.draw_footprint(ax, 20, -10, 30)["area_ratio"] > 1.2
    assert np.isnan(it.footprint(0.0, np.deg2rad(80.0), 0.0)).any()  # the far edge sees the sky
    plt.close(fig)


def test_datum_damping_tends_to_inner_constraints_and_the_shape_is_the_same():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    small = it.draw_datum(ax, -8.0)
    large = it.draw_datum(ax, 2.0)
    plt.close(fig)
    assert small["damped_minus_inner"] < 1e-6 < large["damped_minus_inner"]
    assert small["shape_difference"] < 1e-9  # every datum: the same height differences
    A, _, _ = it.levelling_network()
    assert np.linalg.matrix_rank(A) == A.shape[1] - 1  # the datum defect of a levelling network


def test_explorers_redraw_when_a_slider_moves():
    pytest.importorskip("ipywidgets")
    pytest.importorskip("ipympl")
    for make in (it.footprint_explorer, it.distortion_explorer, it.datum_explorer):
        box = make()
        ax = box.figure.axes[0]
        before = ax.get_title()
        slider = box.children[0].children[0]
        slider.value = slider.max
        assert ax.get_title() != before or make is it.datum_explorer
        assert len(ax.get_children()) > 5
    box = it.datum_explorer()
    ax = box.figure.axes[0]
    label = [t.get_text() for t in ax.get_legend().get_texts()][-1]
    box.children[0].children[0].value = -6.0
    assert [t.get_text() for t in ax.get_legend().get_texts()][-1] != label


def test_the_explorer_leaves_the_backend_alone():
    pytest.importorskip("ipympl")
    import matplotlib

    before = matplotlib.get_backend()
    it.footprint_explorer()
    assert matplotlib.get_backend() == before
