"""Effect economy (docs/core-api.md, shading): a light sample whose contribution is exactly zero
(spot sample outside the cone, area sample behind the light, cos <= 0 at the surface, zero power)
traces no shadow ray, in both backends and both precisions. Counted with ShadeResult.counts."""
import math

import numpy as np
import pytest

from raycast_core import Light, Material, RenderSettings, SceneBuilder
from raycast_core.backends import make_tracer
from raycast_core.plan import EffectPlan


def _floor_with(light):
    b = SceneBuilder()
    b.add_material(Material(color=(1, 1, 1)))
    b.add_object("floor")
    b.add_plane((0, 0, 0), (0, 0, 1))
    b.add_light(light)
    return b.build()


def _shade(scene, backend, prec, xy):
    tr = make_tracer(scene, RenderSettings(backend=backend, precision=prec))
    n = len(xy)
    o = np.c_[xy, np.full(n, 10.0)].astype(prec)
    d = np.tile(np.array([0, 0, -1], prec), (n, 1))
    plan = EffectPlan(shadows=True, shadow_lights=np.ones(len(scene.lights), bool), reflection=False,
                      refraction=False, max_depth=0)
    return tr.shade(o, d, np.zeros(n, prec), np.full(n, np.inf, prec), plan)


@pytest.mark.parametrize("backend", ["cpp", "reference"])
@pytest.mark.parametrize("prec", ["float32", "float64"])
def test_zero_contribution_samples_trace_no_shadow_rays(backend, prec):
    g = np.linspace(-4.05, 4.05, 28)                 # no grid point on the cone edge (see below)
    xy = np.array(np.meshgrid(g, g)).reshape(2, -1).T
    half = math.radians(20)
    spot = Light(kind="spot", position=(0, 0, 5), direction=(0, 0, -1), radiance=(50, 50, 50),
                 spot_cos_half=math.cos(half), spot_blend=0.0)
    r = _shade(_floor_with(spot), backend, prec, xy)
    theta = np.arctan2(np.hypot(xy[:, 0], xy[:, 1]), 5.0)
    assert np.min(np.abs(theta - half)) > 1e-3          # every point clearly in or out of the cone
    inside = theta < half
    assert 0 < inside.sum() < len(xy)
    assert r.counts["shadow"] == int(inside.sum())       # one per lit point, none outside the cone
    assert np.all(r.radiance[~inside] == 0) and np.all(r.radiance[inside] > 0)

    away = Light(kind="spot", position=(0, 0, 5), direction=(0, 0, 1), radiance=(50, 50, 50),
                 spot_cos_half=math.cos(half))
    assert _shade(_floor_with(away), backend, prec, xy).counts["shadow"] == 0

    # An area light above the floor emitting upwards: every sample is behind the light.
    up = Light(kind="area_rect", position=(0, 0, 5), direction=(0, 0, 1), radiance=(5, 5, 5), samples=3)
    assert _shade(_floor_with(up), backend, prec, xy).counts["shadow"] == 0
    # Below the floor: cos <= 0 at the surface.
    below = Light(kind="point", position=(0, 0, -5), radiance=(50, 50, 50))
    assert _shade(_floor_with(below), backend, prec, xy).counts["shadow"] == 0
    # Zero power: E == 0 for every sample.
    dark = Light(kind="point", position=(0, 0, 5), radiance=(0, 0, 0))
    assert _shade(_floor_with(dark), backend, prec, xy).counts["shadow"] == 0
    # Control: the same area light facing the floor traces one shadow ray per sample and point.
    down = Light(kind="area_rect", position=(0, 0, 5), direction=(0, 0, -1), radiance=(5, 5, 5), samples=3)
    assert _shade(_floor_with(down), backend, prec, xy).counts["shadow"] == 9 * len(xy)
