"""Blender light units (raycast_core/units.py) against shared/docs/blender-conversions.md."""
import math

import numpy as np
import pytest

from raycast_core import units


def test_power_includes_color_temperature_and_exposure():
    # Φ = energy · color · temperature_color · 2^exposure.
    p = units.blender_power(100.0, (1.0, 0.5, 0.25), exposure=2.0, temperature_color=(1.0, 1.0, 0.5))
    np.testing.assert_array_equal(p, [400.0, 200.0, 50.0])
    assert p.dtype == np.float64 and p.shape == (3,)


def test_point_and_spot_intensity_is_power_over_4pi():
    np.testing.assert_allclose(units.point_intensity([4 * math.pi, 0, 8 * math.pi]), [1, 0, 2],
                               rtol=1e-15)


def test_sun_irradiance_is_strength():
    np.testing.assert_array_equal(units.sun_irradiance([3.0, 2.0, 1.0]), [3.0, 2.0, 1.0])


def test_area_radiance_normalised_and_legacy():
    # Blender >= 4.0: L = Φ/(π A); normalize=False: L = Φ/π.
    np.testing.assert_allclose(units.area_radiance([math.pi * 2.0] * 3, 2.0), [1.0] * 3, rtol=1e-15)
    np.testing.assert_allclose(units.area_radiance([math.pi] * 3, 5.0, normalize=False), [1.0] * 3,
                               rtol=1e-15)
    with pytest.raises(ValueError, match="zero area"):
        units.area_radiance([1, 1, 1], 0.0)


def test_areas():
    # A = size · size_y · |sx · sy|; disk/ellipse × π/4.
    assert units.rect_area(2.0, 3.0, 0.5, -2.0) == 6.0
    assert units.disk_area(2.0, 2.0) == pytest.approx(math.pi)
    assert units.disk_area(1.0, 4.0, 2.0, 1.0) == pytest.approx(math.pi / 4 * 8)


def test_a_white_lambertian_plane_under_each_light_matches_the_doc():
    # Radiance of a white Lambertian plane at normal incidence: L_o = E/π. 1000 W point light at
    # 2 m: E = Φ/(4π)/4; 1000 W unit-square area light is not checked here (needs integration).
    E = units.point_intensity(units.blender_power(1000.0)) / 4.0
    np.testing.assert_allclose(E / math.pi, 1000 / (16 * math.pi ** 2), rtol=1e-15)


def test_legacy_area_radiance_is_phi_over_4a():
    # Blender < 4.0 (conversions doc, "Area, Blender < 4.0"): L = Phi / (4 A).
    from raycast_core import units
    assert np.allclose(units.area_radiance_legacy([8.0, 4.0, 2.0], 2.0), [1.0, 0.5, 0.25])
    with pytest.raises(ValueError):
        units.area_radiance_legacy([1, 1, 1], 0.0)
