"""Rendering space (raycast_core/rendering_space.py): scenes far from the world origin are traced
in a frame next to the camera, so float32 keeps the precision it has near the origin.

Expected values: the float64 world-space render of the same scene (translation does not change
the picture, only the rounding), and the same scene built at the origin. Tolerances are stated
where used.
"""
import numpy as np
import pytest

from raycast_core import RenderSettings, render
from raycast_core.demo_scenes import diffuse_scene, whitted_scene
from raycast_core.rendering_space import FAR_CELLS, rendering_offset, translate_camera, translate_scene

FAR = (1e5, 1e5, 0.0)


def rmse(a, b):
    return float(np.sqrt(np.mean((np.asarray(a, float)[..., :3] - np.asarray(b, float)[..., :3]) ** 2)))


def test_scenes_near_the_origin_are_traced_in_world_space():
    for scene, cam in (whitted_scene(64, 48), diffuse_scene(64, 48), whitted_scene(64, 48, offset=(30, 0, 0))):
        assert not np.any(rendering_offset(scene, cam, "auto"))
        assert translate_scene(scene, np.zeros(3)) is scene
    # A scene at the origin seen from far away stays where its own coordinates are smallest.
    from dataclasses import replace
    scene, cam = whitted_scene(32, 24)
    m = np.array(cam.world_from_camera)
    m[:3, 3] += (5e4, -3e4, 1e3)
    assert not np.any(rendering_offset(scene, replace(cam, world_from_camera=m), "auto"))
    scene, cam = whitted_scene(48, 36)
    a = render(scene, cam, RenderSettings(render_space="auto"))
    b = render(scene, cam, RenderSettings(render_space="world"))
    np.testing.assert_array_equal(a.combined, b.combined)       # the same code path: bit for bit
    assert a.stats.render_offset == (0.0, 0.0, 0.0)


def test_offset_is_the_snapped_camera_position():
    scene, cam = whitted_scene(32, 24, offset=FAR)
    off = rendering_offset(scene, cam, "auto")
    lo, hi = scene.bounds()
    cell = 2.0 ** round(np.log2(np.max(hi - lo)))
    np.testing.assert_array_equal(off, np.round(cam.position / cell) * cell)
    assert np.max(np.abs(off)) >= FAR_CELLS * cell
    assert np.max(np.abs(cam.position - off)) <= cell          # the camera ends up near the origin
    assert not np.any(rendering_offset(scene, cam, "world"))
    # A small camera move keeps the offset (two-level BVH reuse keys stay the same).
    m = np.array(cam.world_from_camera)
    m[:3, 3] += (0.01 * cell, 0.0, 0.0)
    from dataclasses import replace
    np.testing.assert_array_equal(rendering_offset(scene, replace(cam, world_from_camera=m), "auto"), off)
    with pytest.raises(ValueError):
        RenderSettings(render_space="camera")


def test_translation_moves_positions_only():
    scene, cam = whitted_scene(32, 24, offset=FAR)
    off = np.array([1e5, 1e5, 0.0])
    s2, c2 = translate_scene(scene, off), translate_camera(cam, off)
    np.testing.assert_array_equal(s2.positions, scene.positions - off)
    np.testing.assert_array_equal(s2.sphere_center, scene.sphere_center - off)
    np.testing.assert_array_equal(s2.lights.position, scene.lights.position - off)
    np.testing.assert_array_equal(s2.plane_normal, scene.plane_normal)
    np.testing.assert_array_equal(s2.lights.direction, scene.lights.direction)
    np.testing.assert_array_equal(c2.position, cam.position - off)
    np.testing.assert_array_equal(c2.rotation, cam.rotation)
    # Planes, area-light axes and the other camera kinds.
    from raycast_core import Light, Material, OrthographicCamera, SceneBuilder
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("o")
    b.add_plane((1e5, 2e5, -1.0), (0, 0, 1))
    b.add_sphere((1e5, 2e5, 0.5), 0.5)
    b.add_light(Light("area_rect", position=(1e5, 2e5, 3.0), direction=(0, 0, -1), u=(0.5, 0, 0), v=(0, 0.5, 0),
                      radiance=(1, 1, 1)))
    s3 = b.build()
    t3 = translate_scene(s3, off)
    np.testing.assert_array_equal(t3.plane_point, s3.plane_point - off)
    np.testing.assert_array_equal(t3.plane_normal, s3.plane_normal)
    np.testing.assert_array_equal(t3.lights.u, s3.lights.u)
    np.testing.assert_array_equal(t3.lights.v, s3.lights.v)
    ortho = OrthographicCamera(world_from_camera=cam.world_from_camera, width=8, height=6, ortho_scale=2.0)
    o2 = translate_camera(ortho, off)
    r1 = ortho.generate_rays(np.array([0.5, 7.5]), np.array([0.5, 5.5]))
    r2 = o2.generate_rays(np.array([0.5, 7.5]), np.array([0.5, 5.5]))
    np.testing.assert_allclose(r2.origins, r1.origins - off, atol=1e-9)   # float64 translation
    np.testing.assert_array_equal(r2.directions, r1.directions)


@pytest.mark.parametrize("backend", ["cpp", "reference"])
def test_far_scene_float32_matches_float64(backend):
    W, H = (64, 48) if backend == "cpp" else (24, 18)
    scene, cam = whitted_scene(W, H, offset=FAR)
    near_scene, near_cam = whitted_scene(W, H)
    ref = render(scene, cam, RenderSettings(precision="float64", render_space="world", backend=backend)).combined
    near = render(near_scene, near_cam, RenderSettings(backend=backend)).combined
    auto = render(scene, cam, RenderSettings(backend=backend))
    world = render(scene, cam, RenderSettings(render_space="world", backend=backend)).combined
    assert any(auto.stats.render_offset)
    e_auto, e_world, e_near = rmse(auto.combined, ref), rmse(world, ref), rmse(near, ref)
    # Measured (both backends): float32 near the origin 2e-7 to 4e-7 RMSE against this float64
    # reference, the rebased far render 5e-7 to 1.3e-6, the world-space far render 3e-2 to 3.5e-2
    # (geometry quantised at ~8e-3 units). Bounds: the rebased render within 1e-5 (float32
    # rounding of a scene near the origin, with a 10x margin) and the world-space one above 1e-2.
    assert e_near < 1e-5 and e_auto < 1e-5
    assert e_world > 1e-2


def test_two_level_reuse_survives_a_small_camera_move_far_away():
    """The viewport's two-level tracer shares BLASes between renders; the snapped offset keeps the
    translated geometry, hence the BLAS keys, identical while the camera moves within a cell."""
    from dataclasses import replace
    scene, cam = whitted_scene(32, 24, offset=FAR)
    first = render(scene, cam, RenderSettings(), reuse=True)
    m = np.array(cam.world_from_camera)
    m[:3, 3] += (0.05, 0.0, 0.02)
    cam2 = replace(cam, world_from_camera=m)
    second = render(scene, cam2, RenderSettings(), reuse=first.tracer)
    assert second.stats.render_offset == first.stats.render_offset != (0.0, 0.0, 0.0)
    st = second.tracer.stats()
    assert st["blas_built"] == 0 and st["blas_reused"] > 0
