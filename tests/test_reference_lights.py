"""Light samples (raycast_core/reference/lights.py) against analytic irradiance: inverse-square
falloff, spot cone edges, sun, area lights (rect and disk) vs their closed-form on-axis irradiance."""
import math

import numpy as np
import pytest

import raycast_core as rc
from raycast_core.reference.lights import (cell_centres, concentric_disk, light_samples,
                                           smoothstep01, spot_falloff)


def table(*lights):
    b = rc.SceneBuilder()
    for l in lights:
        b.add_light(l)
    return b.build().lights


def test_point_inverse_square():
    lt = table(rc.Light("point", position=(0, 0, 0), radiance=(2.0, 4.0, 8.0)))
    p = np.array([[1.0, 0, 0], [0, 2.0, 0], [0, 0, -4.0]])
    s = light_samples(lt, 0, p)
    assert s.wi.shape == (1, 3, 3)
    np.testing.assert_allclose(s.dist[0], [1, 2, 4])
    np.testing.assert_allclose(s.wi[0], -p / np.array([1, 2, 4])[:, None])
    np.testing.assert_allclose(s.E[0], np.outer([1, 1 / 4, 1 / 16], [2, 4, 8]), rtol=1e-14)


def test_spot_cone_edges_and_blend():
    half = math.radians(30)
    spot = lambda blend: rc.Light("spot", position=(0, 0, 0), direction=(0, 0, -1),
                                  radiance=(1, 1, 1), spot_cos_half=math.cos(half), spot_blend=blend)
    lt = table(spot(0.0), spot(0.5))
    ang = np.radians([0, 10, 29.9, 30.1, 60])
    p = np.stack([np.sin(ang), 0 * ang, -np.cos(ang)], 1)     # unit distance
    hard = light_samples(lt, 0, p).E[0, :, 0]
    np.testing.assert_allclose(hard, [1, 1, 1, 0, 0], atol=1e-12)
    soft = light_samples(lt, 1, p).E[0, :, 0]
    x = (np.cos(ang) - math.cos(half)) / ((1 - math.cos(half)) * 0.5)
    c = np.clip(x, 0, 1)
    np.testing.assert_allclose(soft, c * c * (3 - 2 * c), atol=1e-12)
    assert soft[0] == 1.0 and soft[3] == 0.0 and 0 < soft[2] < 0.01


def test_spot_falloff_boundaries_and_smoothstep():
    assert spot_falloff(0.5, 0.5, 0.0) == 0.0                 # exactly on the edge: outside
    assert spot_falloff(0.5 + 1e-12, 0.5, 0.0) == 1.0
    assert smoothstep01(-1) == 0 and smoothstep01(2) == 1 and smoothstep01(0.5) == 0.5


def test_sun():
    lt = table(rc.Light("sun", direction=(0, 0, -2), radiance=(3, 3, 3)))
    s = light_samples(lt, 0, np.zeros((2, 3)))
    np.testing.assert_allclose(s.wi[0], [[0, 0, 1], [0, 0, 1]])
    assert np.all(np.isinf(s.dist)) and s.point is None
    np.testing.assert_allclose(s.E[0], 3.0)


def test_cell_centres_and_concentric_map():
    np.testing.assert_allclose(cell_centres(4), [-0.75, -0.25, 0.25, 0.75])
    x, y = concentric_disk(np.array([0.0, 1.0, 0.0, -1.0, 1.0, 0.5]),
                           np.array([0.0, 0.0, 1.0, 0.0, 1.0, 0.5]))
    # Square edge midpoints go to the circle's axes, the corner (1,1) to 45°, (.5,.5) to r=.5 at 45°.
    s = math.sqrt(0.5)
    np.testing.assert_allclose(x, [0, 1, 0, -1, s, 0.5 * s], atol=1e-15)
    np.testing.assert_allclose(y, [0, 0, 1, 0, s, 0.5 * s], atol=1e-15)
    # Concentric squares map to concentric circles: |(x, y)| = max(|a|, |b|).
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-1, 1, (2, 1000))
    x, y = concentric_disk(a, b)
    np.testing.assert_allclose(np.hypot(x, y), np.maximum(np.abs(a), np.abs(b)), rtol=1e-12)


def test_area_rect_on_axis_irradiance_converges_to_closed_form():
    # Square light of half-size a at height h, radiance L, facing down. On-axis irradiance = π L
    # times 4 corner form factors F = (1/2π)[X/√(1+X²) atan(Y/√(1+X²)) + (X<->Y)], X = Y = a/h:
    # so E = 4 π L F = 4 L k atan(k) with k = X/√(1+X²).
    a, h, L = 0.5, 1.0, 2.0
    k = (a / h) / math.sqrt(1 + (a / h) ** 2)
    exact = 4 * L * k * math.atan(k)
    for S, tol in ((4, 0.02), (32, 3e-4)):      # midpoint rule error ~ 1/S² (measured 1.3 % at S=4)
        lt = table(rc.Light("area_rect", position=(0, 0, h), direction=(0, 0, -1),
                            radiance=(L, L, L), u=(a, 0, 0), v=(0, a, 0), samples=S))
        s = light_samples(lt, 0, np.zeros((1, 3)))
        assert s.wi.shape == (S * S, 1, 3)
        cos_s = s.wi[:, 0, 2]                    # receiver normal +z
        E = np.sum(s.E[:, 0, 0] * cos_s)
        assert E == pytest.approx(exact, rel=tol)


def test_area_disk_on_axis_irradiance():
    # Disk of radius R at height h: E = π L R²/(h² + R²) on axis.
    R, h, L = 0.5, 1.0, 1.0
    exact = math.pi * L * R * R / (h * h + R * R)
    lt = table(rc.Light("area_disk", position=(0, 0, h), direction=(0, 0, -1), radiance=(L, L, L),
                        u=(R, 0, 0), v=(0, R, 0), samples=32))
    s = light_samples(lt, 0, np.zeros((1, 3)))
    assert np.all(np.hypot(s.point[:, 0, 0], s.point[:, 0, 1]) < R)
    E = np.sum(s.E[:, 0, 0] * s.wi[:, 0, 2])
    assert E == pytest.approx(exact, rel=2e-3)  # equal-area map, midpoint rule: measured ~1e-4


def test_area_light_one_sided():
    lt = table(rc.Light("area_rect", position=(0, 0, 1), direction=(0, 0, 1), radiance=(1, 1, 1),
                        samples=2))
    s = light_samples(lt, 0, np.zeros((1, 3)))    # receiver below a light that emits upwards
    assert not s.valid.any() and np.all(s.E == 0)
