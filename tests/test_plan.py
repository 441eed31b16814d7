"""The effect planner: which effects a scene calls for, and overrides."""
import numpy as np
import pytest

from raycast_core import Light, Material, RenderSettings, SceneBuilder, VIS_ALL, VIS_CAMERA
from raycast_core.plan import plan_effects


def _scene(materials=(("d", "diffuse"),), spheres=(), planes=(), light=True, cast=True, tris=False):
    b = SceneBuilder()
    idx = {name: b.add_material(Material(name, kind)) for name, kind in materials}
    obj = b.add_object("o")
    for center, mat in spheres:
        b.add_sphere(center, 0.5, idx[mat], obj)
    for point, mat in planes:
        b.add_plane(point, (0, 0, 1), idx[mat], obj)
    if tris:
        b.add_mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), np.array([[0, 1, 2]]), 0, obj)
    if light:
        b.add_light(Light("point", position=(0, 0, 5), radiance=(10, 10, 10), cast_shadow=cast))
    return b.build()


def test_diffuse_only_scene_plans_no_specular_rays():
    s = _scene(spheres=[((0, 0, 1), "d")], planes=[((0, 0, 0), "d")])
    p = plan_effects(s, RenderSettings())
    assert p.shadows and not p.reflection and not p.refraction and p.max_depth == 0


def test_no_lights_no_shadows():
    s = _scene(spheres=[((0, 0, 1), "d")], planes=[((0, 0, 0), "d")], light=False)
    p = plan_effects(s, RenderSettings())
    assert not p.shadows and "no lights" in p.reasons["shadows"]


def test_light_without_shadow_switch_traces_none():
    s = _scene(spheres=[((0, 0, 1), "d")], planes=[((0, 0, 0), "d")], cast=False)
    p = plan_effects(s, RenderSettings())
    assert not p.shadows and not p.shadow_lights.any()


def test_single_convex_primitive_cannot_occlude():
    assert not plan_effects(_scene(spheres=[((0, 0, 1), "d")]), RenderSettings()).shadows
    assert not plan_effects(_scene(planes=[((0, 0, 0), "d")]), RenderSettings()).shadows
    assert plan_effects(_scene(tris=True), RenderSettings()).shadows


def test_single_mirror_sphere_caps_depth_at_one():
    s = _scene(materials=(("d", "diffuse"), ("m", "mirror")), spheres=[((0, 0, 1), "m")],
               planes=[((0, 0, 0), "d")])
    p = plan_effects(s, RenderSettings(max_depth=8))
    assert p.reflection and not p.refraction and p.max_depth == 1
    two = _scene(materials=(("d", "diffuse"), ("m", "mirror")),
                 spheres=[((0, 0, 1), "m"), ((2, 0, 1), "m")], planes=[((0, 0, 0), "d")])
    assert plan_effects(two, RenderSettings(max_depth=8)).max_depth == 8


def test_glass_needs_reflection_and_refraction():
    s = _scene(materials=(("d", "diffuse"), ("g", "glass")), spheres=[((0, 0, 1), "g")],
               planes=[((0, 0, 0), "d")])
    p = plan_effects(s, RenderSettings(max_depth=5))
    assert p.reflection and p.refraction and p.max_depth == 5


def test_unused_material_does_not_turn_effects_on():
    s = _scene(materials=(("d", "diffuse"), ("g", "glass")), spheres=[((0, 0, 1), "d")])
    p = plan_effects(s, RenderSettings())
    assert not p.reflection and not p.refraction


def test_overrides_are_obeyed_and_explained():
    s = _scene(spheres=[((0, 0, 1), "d")], planes=[((0, 0, 0), "d")])
    p = plan_effects(s, RenderSettings(shadows="OFF", reflection="ON", refraction="ON"))
    assert not p.shadows and p.reflection and p.refraction and p.max_depth == 8
    assert "forced off" in p.reasons["shadows"] and "forced on" in p.reasons["reflection"]
    text = p.describe()
    for word in ("shadows", "reflection", "refraction", "max depth", "samples"):
        assert word in text


def test_supersampling_auto_and_off():
    empty = SceneBuilder().build()
    assert plan_effects(empty, RenderSettings(samples=16)).samples == 1
    s = _scene(spheres=[((0, 0, 1), "d")])
    assert plan_effects(s, RenderSettings(samples=16)).samples == 16
    assert plan_effects(s, RenderSettings(samples=16, supersampling="OFF")).samples == 1
