"""Scene/camera -> Mitsuba conversion: sensor rays and light factors against raycast_core.

Tolerances: Mitsuba builds sensor rays in float32 from a float32 to_world and a few dozen
operations, so directions agree with our float64 rays to ~1e-6 rad; we allow 1e-5 rad, while
half a pixel at these resolutions is ~1e-2 rad, so a wrong shift, fit or fov still fails by 1000x.
"""
import dataclasses
import math

import numpy as np
import pytest

from raycast_core import Light, Material, OrthographicCamera, PerspectiveCamera, RenderSettings
from raycast_core import SceneBuilder, plan_effects, render
from raycast_core.demo_scenes import look_at
from validation.whitted_mitsuba import WhittedMitsuba

RNG = np.random.default_rng(1234)


def _scene():
    b = SceneBuilder()
    m = b.add_material(Material("white", "diffuse", (1.0, 1.0, 1.0)))
    b.add_plane((0, 0, 0), (0, 0, 1), m, b.add_object("ground"))
    return b


def _engine(scene, cam):
    return WhittedMitsuba(scene, cam, plan_effects(scene, RenderSettings()))


CAMERAS = [
    dict(width=48, height=36, sensor_fit="AUTO"),
    dict(width=36, height=48, sensor_fit="AUTO", shift_x=0.1, shift_y=-0.2),
    dict(width=36, height=48, sensor_fit="HORIZONTAL", shift_x=-0.3, shift_y=0.15),
    dict(width=48, height=36, sensor_fit="VERTICAL", shift_x=0.25, shift_y=0.3, lens=20.0),
]


@pytest.mark.parametrize("kw", CAMERAS)
def test_perspective_rays_match(kw):
    eye = RNG.uniform(-5, 5, 3) + (0, 0, 6)
    cam = PerspectiveCamera(world_from_camera=look_at(eye, (0.3, -0.2, 0.0)), clip_start=0.5,
                            clip_end=80.0, **kw)
    eng = _engine(_scene().build(), cam)
    px, py = cam.pixel_centers()
    o, d, maxt = eng.camera_rays(px, py)
    ours = cam.generate_rays(px, py)
    ang = np.arccos(np.clip(np.einsum("ij,ij->i", d, ours.directions), -1, 1))
    assert ang.max() < 1e-5
    # Mitsuba starts rays on the near plane: planar distance clip_start from the eye.
    planar = (o - cam.position) @ cam.forward
    np.testing.assert_allclose(planar, cam.clip_start, rtol=1e-5)
    # ... and ends them on the far plane.
    far = (o + maxt[:, None] * d - cam.position) @ cam.forward
    np.testing.assert_allclose(far, cam.clip_end, rtol=1e-5)


@pytest.mark.parametrize("fit,shift", [("AUTO", (0.0, 0.0)), ("VERTICAL", (0.2, -0.1))])
def test_orthographic_rays_match(fit, shift):
    cam = OrthographicCamera(world_from_camera=look_at((1, -6, 4), (0, 0, 0)), width=40, height=30,
                             ortho_scale=5.0, sensor_fit=fit, shift_x=shift[0], shift_y=shift[1],
                             clip_start=0.1)
    eng = _engine(_scene().build(), cam)
    px, py = cam.pixel_centers()
    o, d, _ = eng.camera_rays(px, py)
    ours = cam.generate_rays(px, py)
    np.testing.assert_allclose(d, ours.directions, atol=1e-6)
    # Same line: the origin difference is along the view direction (float32: 1e-5 x scale).
    diff = o - ours.origins
    lateral = diff - (diff @ cam.forward)[:, None] * cam.forward
    assert np.abs(lateral).max() < 1e-5 * 5.0


def _lit_plane(light: Light):
    b = _scene()
    b.add_light(light)
    scene = b.build()
    cam = PerspectiveCamera(world_from_camera=look_at((0, -0.01, 5), (0, 0, 0)), width=24,
                            height=18, lens=50.0)
    return scene, cam


LIGHTS = [
    Light("point", position=(0.3, 0.2, 2.0), radiance=(10.0, 5.0, 2.0)),
    Light("spot", position=(0.0, 0.0, 3.0), direction=(0, 0, -1), radiance=(20.0, 20.0, 20.0),
          spot_cos_half=math.cos(math.radians(30)), spot_blend=0.0),
    Light("sun", direction=(0.3, 0.1, -1.0), radiance=(3.0, 2.0, 1.0)),
    Light("area_rect", position=(0.0, 0.0, 1.5), direction=(0, 0, -1), radiance=(4.0, 4.0, 4.0),
          u=(0.5, 0.0, 0.0), v=(0.0, 0.3, 0.0), samples=3),
    Light("area_disk", position=(0.2, 0.0, 1.2), direction=(0, 0, -1), radiance=(2.0, 3.0, 4.0),
          u=(0.4, 0.0, 0.0), v=(0.0, 0.4, 0.0), samples=4),
]


@pytest.mark.parametrize("light", LIGHTS, ids=lambda l: l.kind)
def test_light_factors(light):
    """A white Lambertian plane under each light: Mitsuba's Whitted radiance equals ours.

    Differences are float32 shading arithmetic (~1e-6 relative); 1e-4 allows for Mitsuba's
    float32 light transforms, while a wrong factor (pi, 4, the cosine) would be >= 20% off."""
    scene, cam = _lit_plane(light)
    res = render(scene, cam, RenderSettings())
    mit = WhittedMitsuba(scene, cam, res.plan).render()
    ours = res.combined[..., :3].astype(np.float64)
    lit = ours.max(-1) > 1e-3
    assert lit.mean() > 0.2
    rel = np.abs(mit.combined - ours).max(-1)[lit] / ours.max(-1)[lit]
    assert rel.max() < 1e-4, rel.max()


def test_unrepresentable_listed():
    b = _scene()
    m = b.add_material(Material("shiny", "diffuse", (0.5, 0.5, 0.5), phong=(0.2, 0.2, 0.2)))
    b.add_sphere((0, 0, 1), 0.5, m, b.add_object("ball", visibility=1))
    b.add_light(Light("spot", position=(0, 0, 3), radiance=(1, 1, 1), spot_cos_half=0.9,
                      spot_blend=0.5, cast_shadow=False))
    scene = b.build()
    cam = PerspectiveCamera(world_from_camera=look_at((0, -4, 2), (0, 0, 0.5)), width=16, height=12)
    notes = " | ".join(_engine(scene, cam).notes)
    for word in ("Blinn-Phong", "visibility", "spot blend", "shadow switch"):
        assert word in notes
