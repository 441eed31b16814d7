"""The real ``blender -b`` command line (Debian's Blender 3.4.1, its own Python): the add-on is
enabled from the repository root, the engine chosen with ``-E``, a still (``-f 1``) and a
two-frame animation (``-s 1 -e 2 -a``) are written. Under 3.4 the compiled core does not load,
so the engine must fall back to the NumPy reference and say so; the PNG must be ours, not EEVEE's:
it equals (to 8-bit rounding) the same scene rendered in-process by bpy 5.0.1.
"""
import json
import os
import shutil
import subprocess

import numpy as np
import pytest

from blender_helpers import BLEND_DIR, ROOT

pytestmark = [pytest.mark.blender,
              pytest.mark.skipif(shutil.which("blender") is None, reason="no blender binary")]

ENABLE = os.path.join(ROOT, "addon", "enable_from_repo.py")


def _blender(tmp_path, *args, pct=25):
    shutil.copy(os.path.join(BLEND_DIR, "whitted.blend"), tmp_path / "whitted.blend")
    cmd = ["blender", "-b", str(tmp_path / "whitted.blend"), "--python", ENABLE,
           "--python-expr", f"import bpy; bpy.context.scene.render.resolution_percentage = {pct}",
           "-E", "WHITTED_RAYCASTER", "-o", "//out_", *args]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    markers = [json.loads(line.split("WHITTED_RAYCASTER:", 1)[1]) for line in p.stdout.splitlines()
               if line.startswith("WHITTED_RAYCASTER: {")]
    return p.stdout, markers


def _srgb8(linear):
    c = np.clip(linear, 0, 1)
    s = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)
    return np.round(s * 255)


def test_cli_still_is_ours(tmp_path, open_blend, bpy_module):
    from PIL import Image
    out, markers = _blender(tmp_path, "-f", "1")
    assert "Blender 3.4" in out
    assert len(markers) == 1 and markers[0]["frame"] == 1
    assert markers[0]["backend"] == "reference"
    assert "using the NumPy reference backend" in out        # the fallback is reported
    png = tmp_path / "out_0001.png"
    assert png.exists()
    img = np.asarray(Image.open(png).convert("RGB"), float)
    assert img.shape == (60, 80, 3)
    # the same scene through bpy 5.0.1 in this process, encoded like Blender's Standard view
    sc = open_blend("whitted", 25)
    bpy_module.ops.render.render()
    from addon.engine import WhittedRenderEngine
    ref = _srgb8(WhittedRenderEngine.last_result.combined[..., :3])
    diff = np.abs(img - ref)
    # 8-bit rounding: at most 1 level; a pixel may differ more where a float32 position rounds
    # differently between the two Blenders' evaluated data (allow 0.5 % of pixels)
    assert (diff.max(-1) > 1).mean() < 0.005, diff.max()


def test_cli_animation_two_frames(tmp_path):
    from PIL import Image
    out, markers = _blender(tmp_path, "-s", "1", "-e", "2", "-a", pct=10)
    assert [m["frame"] for m in markers] == [1, 2]
    a = tmp_path / "out_0001.png"
    b = tmp_path / "out_0002.png"
    assert a.exists() and b.exists()
    ia, ib = (np.asarray(Image.open(p).convert("RGB"), float) for p in (a, b))
    assert ia.shape == (24, 32, 3) and np.abs(ia - ib).max() > 50   # the glass sphere moved
