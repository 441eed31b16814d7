"""Farm pieces without a cluster: frame-range parsing, what counts as a complete frame, one
``frame_task`` called directly (a truncated frame is re-rendered atomically, a crash raises for
Dask to retry and leaves no temporary file, bad input comes back as a value), the `blender -b`
runner, and `farm validate` gathering ONE report over a LocalCluster.
"""
import json
import os
import shutil

import pytest

from farm.render_frame import parse_frames

pytestmark = pytest.mark.blender


def test_parse_frames():
    assert parse_frames("1-4") == [1, 2, 3, 4]
    assert parse_frames("7") == [7]
    assert parse_frames("1-10x3") == [1, 4, 7, 10]
    assert parse_frames("1,4,9-11, 4") == [1, 4, 9, 10, 11]
    assert parse_frames("-2-1") == [-2, -1, 0, 1]
    for bad in ("5-1", "", "1-4x0", "a"):
        with pytest.raises(ValueError):
            parse_frames(bad)


def test_output_pattern_like_blender_o(tmp_path, monkeypatch):
    from farm.render import _absolute_pattern
    monkeypatch.chdir(tmp_path)
    assert _absolute_pattern("//frames/f_") == "//frames/f_"       # relative to the .blend
    assert _absolute_pattern("out/f_##") == str(tmp_path / "out" / "f_##")
    assert _absolute_pattern("out/") == str(tmp_path / "out") + "/"  # a folder stays a folder
    assert _absolute_pattern(None) is None


@pytest.fixture(scope="module")
def anim(tmp_path_factory):
    pytest.importorskip("bpy")
    from farm.testing import make_scene
    d = tmp_path_factory.mktemp("farm_units")
    return {"anim": make_scene(d / "anim.blend", frames=2),
            "nocam": make_scene(d / "nocam.blend", frames=1, camera=False)}


def _job(blend, out, **kw):
    return dict({"blend": blend, "out": str(out), "runner": "bpy", "timeout_s": 120}, **kw)


def test_truncated_frame_is_not_complete_and_is_rerendered(tmp_path, anim):
    pytest.importorskip("OpenImageIO")
    from farm import tasks
    from farm.testing import read_pixels
    final = str(tmp_path / "f_0002.png")
    job = _job(anim["anim"], tmp_path / "f_")
    r = tasks.frame_task(job, 2, final, 64, 48)
    assert r["status"] == "ok" and r["engine"]["frame"] == 2 and r["engine"]["width"] == 64
    good = read_pixels(final)
    assert tasks.is_complete(final, 64, 48)
    assert not tasks.is_complete(final, 32, 24)              # wrong resolution
    assert not tasks.is_complete(str(tmp_path / "missing.png"))
    data = open(final, "rb").read()
    with open(final, "wb") as fh:
        fh.write(data[: len(data) // 2])                      # a partially written file
    assert not tasks.is_complete(final, 64, 48)
    r = tasks.frame_task(job, 2, final, 64, 48)
    assert r["status"] == "ok"
    assert (read_pixels(final) == good).all()
    assert tasks.frame_task(job, 2, final, 64, 48)["status"] == "skipped"
    assert sorted(os.listdir(tmp_path)) == ["f_0002.png"]    # no temporaries left


def test_crash_raises_for_retry_and_cleans_up(tmp_path, anim):
    from farm import tasks
    job = _job(anim["anim"], tmp_path / "f_", python=shutil.which("false"))
    with pytest.raises(tasks.FrameCrash, match="exit 1"):
        tasks.frame_task(job, 1, str(tmp_path / "f_0001.png"), 64, 48)
    assert os.listdir(tmp_path) == []


def test_bad_input_is_a_value(tmp_path, anim):
    from farm import tasks
    r = tasks.frame_task(_job(anim["nocam"], tmp_path / "f_"), 1, str(tmp_path / "f_0001.png"))
    assert r["status"] == "failed" and r["kind"] == "scene"
    assert "no active camera at frame 1" in r["error"]
    r = tasks.frame_task(_job(str(tmp_path / "nope.blend"), tmp_path / "f_"), 1,
                         str(tmp_path / "f_0001.png"))
    assert r["status"] == "failed" and "no such .blend" in r["error"]
    p = tasks.plan_task(_job(anim["anim"], tmp_path / "x_##", frames="2-3"))
    assert p["frames"] == {"2": str(tmp_path / "x_02.png"), "3": str(tmp_path / "x_03.png")}
    assert (p["width"], p["height"], p["file_format"]) == (64, 48, "PNG")


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("blender") is None, reason="no blender binary")
def test_blender_binary_runner(tmp_path):
    """`blender -b` (Debian 3.4.1: NumPy reference backend) writes the frame the same way."""
    from farm import tasks
    from farm.testing import ROOT
    blend = os.path.join(ROOT, "blend_files", "whitted.blend")
    final = str(tmp_path / "w_0002.png")
    r = tasks.frame_task(_job(blend, tmp_path / "w_", runner="blender", timeout_s=240), 2,
                         final, 320, 240)
    assert r["status"] == "ok", r
    assert r["engine"]["backend"] == "reference" and r["engine"]["frame"] == 2
    assert tasks.is_complete(final, 320, 240) and os.listdir(tmp_path) == ["w_0002.png"]


@pytest.mark.slow
def test_validate_gathers_one_report(tmp_path):
    pytest.importorskip("mitsuba")
    from farm.testing import ROOT, farm_cli
    scenes = [os.path.join(ROOT, "blend_files", n + ".blend") for n in ("whitted", "diffuse_only")]
    p = farm_cli("validate", *scenes, str(tmp_path / "missing.blend"), "--out", tmp_path / "rep",
                 "--res-scale", "0.1", "--workers", "2")
    assert p.returncode == 3, p.stdout + p.stderr             # one scene could not run
    assert "missing: ERROR FileNotFoundError" in p.stdout
    report = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert [s["name"] for s in report["scenes"]] == ["whitted", "diffuse_only"]   # given order
    assert report["passed"] and all(s["comparisons"] for s in report["scenes"])
    assert (tmp_path / "rep" / "report.html").stat().st_size > 10000
    assert (tmp_path / "rep" / "whitted_cycles.exr").exists()
