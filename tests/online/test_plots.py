"""Plots of estimates: rendered with Agg to PNG; the artists and their ranges are checked, not pixels."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

import puio  # noqa: E402
from puio.online.plots import plot_estimates  # noqa: E402


@pytest.fixture
def arrays():
    t = np.linspace(0.0, 60.0, 121)
    est = np.c_[1.0 + 0.05 * (t > 10), 0.5 + 0.001 * np.sin(t)]
    std = np.c_[np.full(t.size, 0.01), np.full(t.size, 0.002)]
    truth = np.c_[1.0 + 0.05 * (t > 10), np.full(t.size, 0.5)]
    return t, est, std, truth


def _legend_and_axes_boxes(fig):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legend = fig.legends[0].get_window_extent(renderer)
    return legend, [ax.get_window_extent(renderer) for ax in fig.axes]


def test_band_reference_and_layout(arrays, tmp_path):
    t, est, std, truth = arrays
    fig = plot_estimates((t, est, std), reference=truth, title="Feed estimates")
    fig.savefig(tmp_path / "est.png")
    assert (tmp_path / "est.png").stat().st_size > 0
    assert len(fig.axes) == 2
    assert [ax.get_ylabel() for ax in fig.axes] == ["F", "zF"]
    for j, ax in enumerate(fig.axes):
        (band,) = ax.collections
        verts = band.get_paths()[0].vertices
        np.testing.assert_allclose(verts[:, 1].max(), (est[:, j] + 2 * std[:, j]).max())
        np.testing.assert_allclose(verts[:, 1].min(), (est[:, j] - 2 * std[:, j]).min())
        lines = {ln.get_label(): ln for ln in ax.get_lines()}
        np.testing.assert_array_equal(lines["estimate"].get_ydata(), est[:, j])
        np.testing.assert_array_equal(lines["reference"].get_ydata(), truth[:, j])
        assert ax.get_xlim() == (t[0], t[-1])
        lo, hi = ax.get_ylim()
        assert lo <= (est[:, j] - 2 * std[:, j]).min() and hi >= (est[:, j] + 2 * std[:, j]).max()
    legend, boxes = _legend_and_axes_boxes(fig)
    assert all(legend.x0 >= box.x1 for box in boxes)  # the legend is in the margin, off the data
    assert [x.get_text() for x in fig.legends[0].get_texts()] == ["estimate", "±2σ", "reference"]
    title = fig._suptitle.get_window_extent(fig.canvas.get_renderer())
    assert all(title.y0 >= box.y1 for box in boxes)  # the title is above the axes
    plt.close(fig)


def test_band_width_follows_band(arrays):
    t, est, std, _ = arrays
    fig = plot_estimates((t, est, std), band=3)
    verts = fig.axes[0].collections[0].get_paths()[0].vertices
    np.testing.assert_allclose(verts[:, 1].max(), (est[:, 0] + 3 * std[:, 0]).max())
    assert fig.legends[0].get_texts()[1].get_text() == "±3σ"
    plt.close(fig)
    fig = plot_estimates((t, est))  # no standard deviations: no band
    assert not fig.axes[0].collections
    plt.close(fig)


def test_lab_values_at_their_own_times(arrays):
    t, est, _, _ = arrays
    lab_t = np.array([5.0, 25.0, 45.0])
    lab = np.c_[[1.0, 1.05, 1.05], [0.5, 0.5, 0.5]]
    fig = plot_estimates((t, est), reference=(lab_t, lab))
    ref = [ln for ln in fig.axes[0].get_lines() if ln.get_label() == "reference"][0]
    assert ref.get_linestyle() == "None" and ref.get_marker() == "o"
    np.testing.assert_array_equal(ref.get_xdata(), lab_t)
    plt.close(fig)


def test_a_simulation_result_and_its_truth():
    plant = puio.examples.paper()
    obs = puio.design_observer(plant, decay=0.3, radius=30.0)
    res = puio.simulate(plant, obs, t_end=5.0, dt=0.01, u=[0.02, -0.01], d=[0.01, 0.0])
    fig = plot_estimates(res, reference="truth", names=["d1", "d2"][: res.dhat.shape[1]])
    ref = [ln for ln in fig.axes[0].get_lines() if ln.get_label() == "reference"][0]
    np.testing.assert_array_equal(ref.get_ydata(), res.d[:, 0])
    plt.close(fig)
    fig = plot_estimates(res, which="xhat", columns=[0, 2], reference="truth")
    assert [ax.get_ylabel() for ax in fig.axes] == ["xhat[0]", "xhat[2]"]
    plt.close(fig)


def test_bad_arguments(arrays):
    t, est, std, truth = arrays
    with pytest.raises(puio.DimensionError, match="`std` must have shape"):
        plot_estimates((t, est), std=std[:, :1])
    with pytest.raises(puio.ArgumentError, match="reference='truth'"):
        plot_estimates((t, est), reference="truth")
    with pytest.raises(puio.ArgumentError, match="`names` must have 2 entries"):
        plot_estimates((t, est), names=["F"])
    with pytest.raises(puio.ArgumentError, match="`columns` must be indices below 2"):
        plot_estimates((t, est), columns=[2])
    with pytest.raises(puio.ArgumentError, match="`result` must have `t` and `dhat`"):
        plot_estimates(object())
