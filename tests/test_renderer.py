"""render(): passes, tiles, cancel, the planner's invariants and the two backends agreeing.

Runs on both backends where they exist; small resolutions keep the NumPy reference quick.
"""
import numpy as np
import pytest

import raycast_core as rc
from raycast_core import demo_scenes
from raycast_core.renderer import BACKGROUND_DEPTH, RenderError

BACKENDS = ["reference", "cpp"]


def _settings(backend, **kw):
    return rc.RenderSettings(backend=backend, **kw)


@pytest.fixture(params=BACKENDS)
def backend(request):
    if request.param == "cpp":
        pytest.importorskip("raycast_core.backend_cpp")
    else:
        pytest.importorskip("raycast_core.reference.tracer")
    return request.param


def test_object_index_pass(backend):
    """The object index pass is each hit object's pass_index (0 on a miss), and all zero when
    every pass_index is 0 (render skips the lookup then)."""
    def scene_with(index):
        b = rc.SceneBuilder()
        b.add_material(rc.Material())
        b.add_sphere((0, 0, 0), 1.0, object_id=b.add_object("ball", pass_index=index))
        b.add_plane((0, 0, -1), (0, 0, 1), object_id=b.add_object("floor"))
        b.add_light(rc.Light("point", position=(0, -4, 4), radiance=(50, 50, 50)))
        return b.build()
    cam = rc.PerspectiveCamera(world_from_camera=demo_scenes.look_at((0, -6, 0.5), (0, 0, 0.5)), width=24, height=18)
    r = rc.render(scene_with(7), cam, _settings(backend))
    ball, floor = r.object_id == 0, r.object_id == 1
    assert ball.any() and floor.any() and (r.object_id == -1).any()
    assert np.all(r.object_index[ball] == 7) and np.all(r.object_index[~ball] == 0)
    assert not np.any(rc.render(scene_with(0), cam, _settings(backend)).object_index)


def test_passes_shapes_and_background(backend):
    scene, cam = demo_scenes.whitted_scene(40, 30)   # finite floor: the sky shows at the top
    r = rc.render(scene, cam, _settings(backend, transparent_film=True))
    assert r.combined.shape == (30, 40, 4) and r.combined.dtype == np.float32
    bg = r.object_id == -1
    assert bg.any() and (~bg).any()
    assert np.all(r.combined[bg] == 0) and np.all(r.combined[~bg, 3] == 1)
    assert np.all(r.depth[bg] == BACKGROUND_DEPTH) and np.all(r.depth[~bg] > 0)
    assert np.allclose(np.linalg.norm(r.normal[~bg], axis=1), 1, atol=1e-5)
    # normals face the camera: the view direction and the normal point against each other
    px, py = cam.pixel_centers()
    d = cam.generate_rays(px, py).directions.reshape(30, 40, 3)
    assert np.all(np.einsum("ijk,ijk->ij", d, r.normal)[~bg] < 1e-6)


def test_depth_is_distance_along_the_view_axis(backend):
    # A plane facing the camera at distance 5: Blender's Z is 5 for every pixel, whatever the angle.
    b = rc.SceneBuilder()
    b.add_material(rc.Material())
    b.add_plane((0, 0, -5), (0, 0, 1), 0, b.add_object("wall"))
    cam = rc.PerspectiveCamera(width=16, height=12, lens=20.0)
    r = rc.render(b.build(), cam, _settings(backend))
    # float32 tracing: t ~ 5 carries ~1e-6 relative rounding, so 1e-5 absolute is ample.
    assert np.allclose(r.depth, 5.0, atol=1e-5)


def test_diffuse_only_scene_traces_no_specular_rays_and_matches_forced_on(backend):
    scene, cam = demo_scenes.diffuse_scene(32, 24)
    auto = rc.render(scene, cam, _settings(backend))
    c = auto.stats.counts
    assert c["reflection"] == 0 and c["refraction"] == 0 and c["shadow"] > 0
    forced = rc.render(scene, cam, _settings(backend, shadows="ON", reflection="ON",
                                             refraction="ON"))
    assert np.array_equal(auto.combined, forced.combined)


def test_no_lights_traces_no_shadow_rays(backend):
    b = rc.SceneBuilder()
    b.add_material(rc.Material("e", emission=(1, 0.5, 0.2)))
    obj = b.add_object("o")
    b.add_sphere((0, 0, -4), 1, 0, obj)
    b.add_sphere((1, 0, -6), 1, 0, obj)
    cam = rc.PerspectiveCamera(width=16, height=12)
    r = rc.render(b.build(), cam, _settings(backend))
    assert r.stats.counts["shadow"] == 0 and not r.plan.shadows
    forced = rc.render(b.build(), cam, _settings(backend, shadows="ON"))
    assert np.array_equal(r.combined, forced.combined)


def test_whitted_scene_planner_matches_every_effect_forced_on(backend):
    scene, cam = demo_scenes.whitted_scene(32, 24)
    auto = rc.render(scene, cam, _settings(backend))
    forced = rc.render(scene, cam, _settings(backend, shadows="ON", reflection="ON",
                                             refraction="ON", supersampling="ON"))
    assert auto.stats.counts["reflection"] > 0 and auto.stats.counts["refraction"] > 0
    assert np.array_equal(auto.combined, forced.combined)


def test_tiles_do_not_change_the_picture(backend):
    scene, cam = demo_scenes.whitted_scene(30, 20)
    a = rc.render(scene, cam, _settings(backend, tile_size=7, samples=4,
                                        pixel_filter="blackman_harris"))
    b = rc.render(scene, cam, _settings(backend, tile_size=64, samples=4,
                                        pixel_filter="blackman_harris"))
    # Same samples, same weights; only the summation order of the splat may differ (1e-6).
    assert np.allclose(a.combined, b.combined, atol=1e-6)


def test_progress_and_cancel(backend):
    scene, cam = demo_scenes.diffuse_scene(32, 32)
    seen = []
    r = rc.render(scene, cam, _settings(backend, tile_size=16),
                  on_tile=lambda f, rect, res: seen.append((f, rect)),
                  should_cancel=lambda: len(seen) >= 2)
    assert r.cancelled and len(seen) == 2 and seen[-1][0] == 0.5
    assert np.all(r.combined[16:] == 0)        # the unrendered half stays empty


def test_supersampling_converges_to_the_pixel_average(backend):
    # A half-covered pixel: with many samples the box-filtered alpha approaches the covered share.
    b = rc.SceneBuilder()
    b.add_material(rc.Material(emission=(1, 1, 1), color=(0, 0, 0)))
    # A plane edge is not possible; use a big sphere whose silhouette crosses the image.
    b.add_sphere((0.0, 0.0, -1e3), 1e3 - 1.0, 0, b.add_object("s"))
    cam = rc.OrthographicCamera(width=4, height=4, ortho_scale=4.0,
                                world_from_camera=np.array([[1, 0, 0, 998.5], [0, 1, 0, 0],
                                                            [0, 0, 1, 10], [0, 0, 0, 1.0]]))
    r = rc.render(b.build(), cam, _settings(backend, samples=256, transparent_film=True))
    alpha = r.combined[..., 3]
    # Silhouette near x = 999 - 998.5 = 0.5 + ... columns 0,1 inside, 2 partly, 3 outside.
    assert np.all(alpha[:, :2] == 1) and np.all(alpha[:, 3] == 0)
    assert np.all((alpha[:, 2] > 0.3) & (alpha[:, 2] < 0.7))


def test_huge_resolution_is_refused_with_a_message(backend):
    scene, _ = demo_scenes.diffuse_scene(8, 8)
    cam = rc.PerspectiveCamera(width=200000, height=200000)
    with pytest.raises(RenderError, match="resolution"):
        rc.render(scene, cam, _settings(backend))


def test_backends_agree_on_bundled_scenes():
    pytest.importorskip("raycast_core.backend_cpp")
    pytest.importorskip("raycast_core.reference.tracer")
    for make in (demo_scenes.whitted_scene, demo_scenes.diffuse_scene):
        scene, cam = make(48, 36)
        ref = rc.render(scene, cam, _settings("reference"))
        cpp = rc.render(scene, cam, _settings("cpp"))
        # Both trace in float32 with the same formulas but different operation order; pixels whose
        # centre ray passes within float32 rounding of a silhouette or shadow edge may differ
        # entirely, so compare the share of differing pixels and the typical error.
        diff = np.abs(ref.combined - cpp.combined).max(axis=2)
        rel = diff / np.maximum(np.abs(ref.combined).max(axis=2), 1e-3)
        assert np.mean(rel > 1e-3) < 0.01, f"{make.__name__}: {np.mean(rel > 1e-3):.3%} pixels differ"
        assert np.median(rel) < 1e-5
        assert np.array_equal(ref.object_id == -1, cpp.object_id == -1) or \
            np.mean((ref.object_id == -1) != (cpp.object_id == -1)) < 0.01
        for k in ("camera", "reflection", "refraction"):
            assert abs(ref.stats.counts[k] - cpp.stats.counts[k]) <= 0.01 * ref.stats.counts[k] + 2


@pytest.mark.parametrize("backend,cpp_film", [("reference", True), ("cpp", True), ("cpp", False)])
def test_data_passes_honour_camera_visibility_at_every_sample_count(backend, cpp_film):
    """An object hidden from camera rays (visibility without VIS_CAMERA) must be missing from the
    depth, normal, object and material passes at 1 spp and above alike: the data passes come from
    pixel-centre rays, which above 1 spp used to be traced with VIS_ALL (the hidden object then
    showed up in them), while the shaded samples and the 1-spp passes use camera visibility."""
    from raycast_core import Material, SceneBuilder
    from raycast_core.scene import VIS_ALL, VIS_CAMERA
    b = SceneBuilder()
    b.add_material(Material("wall"))
    b.add_material(Material("ghost", color=(0.2, 0.9, 0.2)))
    wall = b.add_object("wall")
    b.add_plane((0, 3.0, 0), (0, -1, 0), material=0, object_id=wall)
    ghost = b.add_object("ghost", visibility=VIS_ALL & ~VIS_CAMERA)
    b.add_sphere((0, 0, 0.8), 1.0, material=1, object_id=ghost)
    b.add_light(rc.Light("point", position=(2, -4, 4), radiance=(50, 50, 50)))
    scene = b.build()
    cam = rc.PerspectiveCamera(world_from_camera=demo_scenes.look_at((0, -6, 0.8), (0, 0, 0.8)), width=24,
                               height=16)
    out = {}
    for n in (1, 4):
        st = rc.RenderSettings(backend=backend, samples=n, pixel_filter="box")
        out[n] = rc.render(scene, cam, st, _cpp_film=cpp_film)
        assert (out[n].object_id == wall).all()          # every pixel sees the wall, none the ghost
        assert (out[n].material_index == 0).all()
    np.testing.assert_array_equal(out[1].object_id, out[4].object_id)
    np.testing.assert_array_equal(out[1].depth, out[4].depth)   # the same centre ray, same hit
    np.testing.assert_array_equal(out[1].normal, out[4].normal)
