"""The cross-check passes on small correct scenes and MUST fail on perturbed renders.

Perturbations are applied to our render only (Mitsuba sees the true scene): a camera shifted by
half a pixel, a light 10% too bright, a wrong IOR (1.5 -> 1.4). Each must fail the exact
comparison (thresholds and their reasons: validation/compare.py); the report must say FAIL.
"""
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from raycast_core.demo_scenes import diffuse_scene, whitted_scene
from validation import compare as C
from validation.pipeline import run_scene
from validation.report import write_report

EXACT = "ours vs Mitsuba Whitted (exact)"


@pytest.fixture(scope="module")
def whitted():
    return whitted_scene(48, 36)


def test_small_scenes_pass(tmp_path, whitted):
    runs = [run_scene("whitted", *whitted, aa_axis=2),
            run_scene("diffuse", *diffuse_scene(48, 36), aa_axis=2)]
    for run in runs:
        for label, comp in run.comparisons.items():
            assert comp.passed, (run.name, label, [vars(c) for c in comp.checks if not c.passed])
    html, js = write_report(runs, tmp_path)
    data = json.loads(js.read_text())
    assert data["passed"] is True and len(data["scenes"]) == 2
    page = html.read_text()
    assert page.count("data:image/png;base64,") >= 8 and "FAIL" not in page


def _failed_checks(run, label=EXACT):
    return [c.name for c in run.comparisons[label].checks if not c.passed]


def test_half_pixel_camera_shift_fails(tmp_path, whitted):
    scene, cam = whitted
    shifted = dataclasses.replace(cam, shift_x=cam.shift_x + 0.5 / cam.width)
    run = run_scene("shifted", scene, cam, aa_axis=1, ours_camera=shifted)
    assert not run.passed
    assert any("depth" in n for n in _failed_checks(run))
    html, _ = write_report([run], tmp_path)
    assert "FAIL" in html.read_text()


def test_light_ten_percent_too_bright_fails(whitted):
    scene, cam = whitted
    lights = dataclasses.replace(scene.lights, radiance=scene.lights.radiance * 1.1)
    run = run_scene("bright", scene, cam, aa_axis=2, ours_scene=dataclasses.replace(scene, lights=lights))
    assert not run.passed
    assert any("radiance" in n for n in _failed_checks(run))
    # Geometry is untouched: those checks still pass, so the failure is specific.
    assert run.comparisons["ours vs Mitsuba aov (geometry)"].passed
    assert not run.comparisons["ours vs Mitsuba (anti-aliased)"].passed


def test_wrong_ior_fails():
    """At 48x36 every glass pixel neighbours a discontinuity of some significant branch (rim,
    TIR, the shadow seen through it) and is masked; at 96x72 some are checked and must fail."""
    scene, cam = whitted_scene(96, 72)
    mats = dataclasses.replace(scene.materials,
                               ior=np.where(scene.materials.kind == 2, 1.4, scene.materials.ior))
    run = run_scene("ior", scene, cam, aa_axis=1, ours_scene=dataclasses.replace(scene, materials=mats))
    assert not run.passed
    assert any("radiance" in n for n in _failed_checks(run))
    comp = run.comparisons[EXACT]
    assert comp.metrics["checked_share"] > 0.5 and comp.metrics["rgb_err_max"] > 1e-2


def test_compare_metrics_basic():
    rng = np.random.default_rng(7)
    a = rng.uniform(0.1, 1.0, (12, 16, 3)).astype(np.float32)
    same = C.compare(C.Passes(a), C.Passes(a.copy()), C.EXACT)
    assert same.passed and same.metrics["rgb_err_max"] == 0.0
    assert same.thresholds.psnr_db == pytest.approx(-10 * np.log10(1.01 ** 2 * 1e-6))
    off = C.compare(C.Passes(a * 1.01), C.Passes(a), C.EXACT)
    assert not off.passed and off.metrics["rgb_err_max"] == pytest.approx(0.01, rel=0.05)
    n = np.zeros((4, 4, 3)); n[..., 2] = 1
    m = n.copy(); m[0, 0] = (np.sin(0.01), 0, np.cos(0.01))
    assert C.normal_angle_deg(m, n)[0, 0] == pytest.approx(np.degrees(0.01), rel=1e-6)


@pytest.mark.slow
def test_cli_demo_full_resolution(tmp_path):
    """The CLI on the bundled scenes at 160x120: exit code 0 and a report with both scenes."""
    from validation.__main__ import main
    assert main(["--demo", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "report.json").read_text())
    assert [s["passed"] for s in data["scenes"]] == [True, True]


@pytest.mark.slow
def test_cli_blend_files_quarter_resolution(tmp_path):
    """Every bundled .blend (Cycles through bpy) plus the demo scenes at --res-scale 0.25."""
    import glob
    from validation.__main__ import main
    blends = sorted(glob.glob(str(Path(__file__).parent.parent / "blend_files" / "*.blend")))
    assert main([*blends, "--demo", "--out", str(tmp_path), "--res-scale", "0.25"]) == 0
    data = json.loads((tmp_path / "report.json").read_text())
    assert len(data["scenes"]) == len(blends) + 2 and data["passed"] is True
