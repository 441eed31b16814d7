"""Stratified pixel samples and reconstruction filters."""
import numpy as np
import pytest

from raycast_core.sampling import (blackman_harris, filter_weight, pixel_samples,
                                   stratified_offsets)


def test_one_sample_is_the_pixel_centre():
    px, py, rows, cols = pixel_samples(2, 3, 5, 7, 1, seed=0)
    assert np.array_equal(px, cols + 0.5) and np.array_equal(py, rows + 0.5)


@pytest.mark.parametrize("n", [4, 9, 16])
def test_jittered_grid_has_one_sample_per_stratum(n):
    k = int(np.sqrt(n))
    ox, oy = stratified_offsets(np.arange(50), np.arange(50) * 3, n, seed=1)
    cell = np.floor(ox * k) + k * np.floor(oy * k)
    assert np.all(np.sort(cell, axis=1) == np.arange(n))


@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_n_rooks_is_stratified_in_x_and_y(n):
    ox, oy = stratified_offsets(np.arange(40), np.zeros(40), n, seed=2)
    assert np.all(np.sort(np.floor(ox * n), 1) == np.arange(n))
    assert np.all(np.sort(np.floor(oy * n), 1) == np.arange(n))


def test_samples_are_reproducible_and_depend_on_seed_and_pixel():
    a = stratified_offsets(np.array([4]), np.array([7]), 16, seed=3)
    b = stratified_offsets(np.array([4]), np.array([7]), 16, seed=3)
    c = stratified_offsets(np.array([4]), np.array([7]), 16, seed=4)
    d = stratified_offsets(np.array([4]), np.array([8]), 16, seed=3)
    assert np.array_equal(a[0], b[0]) and not np.array_equal(a[0], c[0])
    assert not np.array_equal(a[0], d[0])
    # tile-independence: the same pixel inside a bigger rectangle gets the same samples
    px1, _, r1, c1 = pixel_samples(7, 4, 8, 5, 16, seed=3)
    px2, _, r2, c2 = pixel_samples(0, 0, 10, 10, 16, seed=3)
    sel = (r2 == 4) & (c2 == 7)
    assert np.array_equal(px1, px2[sel])


def test_blackman_harris_shape():
    # Peak 1.0 at the centre (the coefficients sum to 0.35875+0.48829+0.14128+0.01168 = 1),
    # ~0 at the edges (the 4-term window's end value is 6e-5), zero outside.
    assert blackman_harris(np.array([0.0]), 1.5)[0] == pytest.approx(1.0, abs=1e-12)
    assert abs(blackman_harris(np.array([0.7499]), 1.5)[0]) < 1e-3
    assert blackman_harris(np.array([0.76, -0.8]), 1.5).tolist() == [0.0, 0.0]
    x = np.linspace(-0.7, 0.7, 15)
    assert np.allclose(blackman_harris(x, 1.5), blackman_harris(-x, 1.5))


def test_box_filter_footprint_is_half_open():
    w = filter_weight("box", 1.0, np.array([-0.5, 0.4999, 0.5]), np.zeros(3))
    assert w.tolist() == [1.0, 1.0, 0.0]


def test_settings_reject_non_finite_filter_and_epsilon():
    from raycast_core import RenderSettings
    for kw in ({"filter_width": float("inf")}, {"fixed_epsilon": float("inf")},
               {"filter_width": float("nan")}, {"fixed_epsilon": -1.0}):
        with pytest.raises(ValueError, match="finite"):
            RenderSettings(**kw)
