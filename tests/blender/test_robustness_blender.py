"""Blender-side hard cases (issue: robustness): a camera inside an object, a resolution that would
exhaust memory, cancelling half-way, and memory over repeated renders in one session.

Runs in-process with bpy 5.0.1 and the add-on registered (conftest). The other bad scenes (NaN
vertices, empty scene, no camera, zero ortho scale, unsupported nodes) are in test_engine.py.
"""
import json
import os
import resource

import numpy as np
import pytest

pytestmark = pytest.mark.blender


def _engine():
    from addon.engine import WhittedRenderEngine
    return WhittedRenderEngine


def _marker(sc):
    return json.loads(sc["whitted_last_render"])


def test_camera_inside_an_object_renders_without_error(open_blend, render_to_exr, bpy_module):
    sc = open_blend("whitted", 10, backend="cpp")
    glass = bpy_module.data.objects["GlassSphere"]
    sc.camera.location = glass.matrix_world.translation           # the eye at the sphere centre
    sc.camera.rotation_euler = (1.3, 0.0, 0.3)
    passes = render_to_exr(sc, "inside")
    info = _marker(sc)
    assert "error" not in info and info["rays"]["camera"] == info["width"] * info["height"]
    rgba = passes["Combined"]
    assert np.all(np.isfinite(rgba)) and rgba[..., :3].max() > 0
    # Every camera ray starts inside the glass: the first hit is the sphere seen from inside.
    assert np.all(passes["IndexOB"][..., 0] == glass.pass_index)


def test_huge_resolution_is_refused_before_blender_allocates(open_blend, bpy_module):
    sc = open_blend("whitted", 100, backend="cpp")
    sc.render.resolution_x = sc.render.resolution_y = 65536         # Blender's maximum: 4.3 G pixels
    with pytest.raises(RuntimeError, match="resolution"):
        bpy_module.ops.render.render()
    assert "above the supported maximum" in _marker(sc)["error"]


def test_cancel_half_way_stops_between_tiles(open_blend, bpy_module, monkeypatch):
    sc = open_blend("whitted", 50, backend="cpp")
    sc.whitted.tile_size = 16                   # 160x120 -> 80 tiles
    calls = {"n": 0}

    def should_cancel(self):                   # Esc after three tiles: test_break() turns True
        calls["n"] += 1
        return calls["n"] > 3
    # test_break itself is an RNA function that Python cannot override; the engine polls it
    # through its own should_cancel, which is what is replaced here.
    monkeypatch.setattr(_engine(), "should_cancel", should_cancel)
    bpy_module.ops.render.render()
    info = _marker(sc)
    assert info["cancelled"] is True
    rendered = _engine().last_result
    assert rendered.cancelled
    # only the tiles before the cancel were traced: far fewer camera rays than pixels
    assert 0 < info["rays"]["camera"] < info["width"] * info["height"] / 2


def _rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def test_repeated_renders_do_not_grow_memory(open_blend, bpy_module, capsys):
    # suzanne at 50 %: 15.7k triangles; a render that leaked its scene arrays, BVH or result
    # buffers would keep >= 2 MiB per render (positions+normals 0.5 MiB, BVH ~1 MiB, passes
    # 160x120x44 B = 0.8 MiB), so 20 renders would add >= 40 MiB. The bound, 16 MiB over 20
    # renders after warm-up, allows allocator noise (arenas, Blender's render-result caches)
    # while still failing any per-render leak of that size.
    sc = open_blend("suzanne", 50, backend="cpp")
    for _ in range(3):                          # warm-up: imports, pools, Blender's caches
        bpy_module.ops.render.render()
    before = _rss_mib()
    for _ in range(20):
        bpy_module.ops.render.render()
    after = _rss_mib()
    with capsys.disabled():
        print(f"\n[memory] RSS over 20 renders of suzanne 160x120: {before:.1f} -> {after:.1f} MiB "
              f"({after - before:+.1f} MiB)")
    assert "error" not in _marker(sc)
    assert after - before < 16.0


def test_zero_area_faces_are_dropped_and_reported(open_blend, bpy_module):
    sc = open_blend("diffuse_only", 10, backend="cpp")
    me = bpy_module.data.objects["Cube"].data
    co = np.zeros(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    co[1] = co[0]                       # collapse one edge: every face on it loses its area
    me.vertices.foreach_set("co", co.ravel())
    me.update()
    bpy_module.ops.render.render()
    info = _marker(sc)
    assert "error" not in info
    assert any("zero-area" in w for w in info["warnings"]), info["warnings"]
