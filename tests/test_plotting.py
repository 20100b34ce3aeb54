import matplotlib.pyplot as plt
import numpy as np
import pytest

from cx_bodysize.plotting import plot_parallax_raster, plot_raster


def test_plot_raster_returns_axes_and_keeps_inputs():
    i = np.array([0, 1, 2, 1])
    t = np.array([1.0, 2.0, 3.0, 4.0])
    i0, t0 = i.copy(), t.copy()
    ax = plot_raster(i, t)
    assert ax.get_xlabel() == "time (ms)"
    offsets = ax.collections[0].get_offsets()
    np.testing.assert_array_equal(offsets[:, 0], t)
    np.testing.assert_array_equal(offsets[:, 1], i)
    np.testing.assert_array_equal(i, i0)
    np.testing.assert_array_equal(t, t0)
    plt.close(ax.figure)


def test_plot_raster_draws_on_given_axes():
    fig, ax = plt.subplots()
    assert plot_raster([0], [1.0], ax=ax) is ax
    plt.close(fig)


def test_plot_raster_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match="one shape"):
        plot_raster([0, 1], [1.0])


def test_parallax_raster_shows_both_layers(pb_net):
    est = pb_net.estimate(0.7, 0.9)
    ax = plot_parallax_raster(est)
    assert len(ax.collections) == 2
    assert ax.collections[1].get_offsets().shape[0] == est.layer2_spikes[0].size
    plt.close(ax.figure)
