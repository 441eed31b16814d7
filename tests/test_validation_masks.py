"""Masks, ties and fallbacks of the cross-check (validation/compare.py, conventions.py).

Each test builds a case where the harness must NOT fail (an id tie at a shared edge, a radiance
jump at a silhouette, a spot's blend ramp that Mitsuba models differently) next to one where it
MUST fail (different depths, the same jump away from any edge, a spot 10% too bright outside the
ramp), so that masking is shown to leave everything else at full strictness.
"""
import dataclasses
import math

import numpy as np
import pytest

from raycast_core import Light, Material, PerspectiveCamera, RenderSettings, SceneBuilder
from raycast_core.demo_scenes import diffuse_scene, look_at
from validation import compare as C
from validation import conventions as CV
from validation.pipeline import run_scene

EXACT = "ours vs Mitsuba Whitted (exact)"


def _two_walls(depth_b):
    """Ids 0 | 1 split at column 8; the reference puts column 8 on the other side."""
    ids = np.zeros((12, 16), np.int32)
    ids[:, 8:] = 1
    ref_ids = ids.copy()
    ref_ids[:, 8] = 0
    depth = np.full((12, 16), 5.0, np.float32)
    ref_depth = depth.copy()
    ref_depth[:, 8] = depth_b
    n = np.zeros((12, 16, 3), np.float32)
    n[..., 2] = 1
    return C.Passes(None, depth, n, ids), C.Passes(None, ref_depth, n, ref_ids)


def test_id_tie_is_not_an_error():
    ours, ref = _two_walls(5.0 * (1 + 1e-6))            # same depth: a shared edge
    comp = C.compare(ours, ref, C.EXACT)
    assert comp.passed
    assert comp.metrics["id_tie_share"] == pytest.approx(1 / 16)
    assert comp.metrics["id_mismatch_share"] == 0.0


def test_id_mismatch_with_other_depth_fails():
    ours, ref = _two_walls(5.5)                          # a different surface: a real error
    comp = C.compare(ours, ref, C.EXACT)
    assert not comp.passed
    assert comp.metrics["id_mismatch_share"] == pytest.approx(1 / 16)


def _square(rgb_jump_at):
    ids = np.full((12, 16), -1, np.int32)
    ids[3:9, 4:12] = 0
    rgb = np.where((ids >= 0)[..., None], 0.5, 0.1).astype(np.float32) * np.ones(3, np.float32)
    ours = rgb.copy()
    ours[rgb_jump_at] *= 1.2
    return C.Passes(ours, None, None, ids), C.Passes(rgb, None, None, ids)


def test_silhouette_pixels_masked_interior_checked():
    ours, ref = _square((3, 6))                          # on the square's border
    comp = C.compare(ours, ref, C.EXACT)
    assert comp.passed and comp.metrics["masked: silhouette/object-edge pixels"] > 0
    ours, ref = _square((5, 7))                          # strictly inside
    comp = C.compare(ours, ref, C.EXACT)
    assert not comp.passed and comp.metrics["rgb_err_max"] == pytest.approx(0.2, rel=0.02)


def test_discontinuities_and_dilate():
    hit = np.zeros((5, 5), bool)
    hit[2, 2] = True
    edge = CV.discontinuities(hit)
    assert edge.sum() == 9                               # the pixel and its 8 neighbours
    assert CV.dilate(hit).sum() == 9
    mats = np.zeros((5, 5), np.int32)
    mats[:, 3:] = 1
    assert CV.discontinuities(np.ones((5, 5), bool), None, mats)[:, 2:4].all()


def _spot_scene(blend, scale=1.0):
    b = SceneBuilder()
    m = b.add_material(Material("white", "diffuse", (0.8, 0.8, 0.8)))
    b.add_plane((0, 0, 0), (0, 0, 1), m, b.add_object("floor"))
    b.add_light(Light("spot", position=(0, 0, 3), direction=(0, 0, -1),
                      radiance=(30.0 * scale,) * 3, spot_cos_half=math.cos(math.radians(35)),
                      spot_blend=blend))
    cam = PerspectiveCamera(world_from_camera=look_at((0, -0.01, 6), (0, 0, 0)), width=40,
                            height=30, lens=30.0)
    return b.build(), cam


def test_spot_ramp_masked_and_reported():
    scene, cam = _spot_scene(0.5)
    run = run_scene("spot", scene, cam, aa_axis=1)
    comp = run.comparisons[EXACT]
    share = comp.metrics["masked: spot falloff ramp (blend > 0)"]
    assert comp.passed and 0.05 < share < 0.9
    assert any("spot falloff ramp" in n for n in run.notes)
    # Without the mask the linear-vs-smoothstep ramp fails: the mask is needed, not decorative.
    ids = np.zeros((cam.height, cam.width), np.int32)
    bare = C.compare(C.Passes(run.images["ours"], None, None, ids),
                     C.Passes(run.images["mitsuba"], None, None, ids), C.EXACT)
    assert not bare.passed and bare.metrics["rgb_err_max"] > 0.05


def test_spot_ramp_mask_is_the_ramp_only():
    scene, cam = _spot_scene(0.5)
    fh = CV.first_hits(scene, cam, RenderSettings())
    ramp = CV.SPOT_RAMP.mask(scene, fh)
    p = fh["position"]
    cos_t = 3.0 / np.linalg.norm(p - (0, 0, 3), axis=-1)
    lo, hi = CV.spot_cones(scene, 0)["ours"]
    np.testing.assert_array_equal(ramp, fh["hit"] & (cos_t > lo) & (cos_t < hi))
    assert CV.SPOT_RAMP.mask(_spot_scene(0.0)[0], fh) is None    # blend 0: nothing differs


def test_spot_too_bright_still_fails_outside_the_ramp():
    scene, cam = _spot_scene(0.5)
    bright, _ = _spot_scene(0.5, scale=1.1)
    run = run_scene("spot", scene, cam, aa_axis=1, ours_scene=bright)
    assert not run.comparisons[EXACT].passed


def test_scalar_fallback_tiny_scene(monkeypatch):
    """Forcing the llvm failure selects scalar_rgb, says so, and still checks (and fails) as
    strictly: 16x12, one ray at a time."""
    from validation import mitsuba_scene
    monkeypatch.setenv(mitsuba_scene.NO_LLVM_ENV, "1")
    try:
        scene, cam = diffuse_scene(16, 12)
        run = run_scene("scalar", scene, cam, aa_axis=2)
        assert run.passed, [(l, [vars(c) for c in comp.checks if not c.passed])
                            for l, comp in run.comparisons.items()]
        assert any("scalar_rgb fallback" in n and "unavailable" in n for n in run.notes)
        lights = dataclasses.replace(scene.lights, radiance=scene.lights.radiance * 1.1)
        bad = run_scene("scalar", scene, cam, aa_axis=1,
                        ours_scene=dataclasses.replace(scene, lights=lights))
        assert not bad.comparisons[EXACT].passed
    finally:
        monkeypatch.delenv(mitsuba_scene.NO_LLVM_ENV)
        mitsuba_scene.import_mitsuba("llvm_ad_rgb")
