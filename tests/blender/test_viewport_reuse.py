"""The Rendered viewport keeps the bottom-level BVHs of untouched meshes across renders
(ProgressiveRender passes the last two-level tracer to raycast_core.render(reuse=...)).

Expected: after moving the floor of suzanne.blend, the next render rebuilds exactly one BVH (the
floor's) and reuses Suzanne's; the image equals a fresh single-level render bit for bit.
"""
import time

import numpy as np
import pytest

from test_viewport import _backend, _cam_matrix, _edit, _proj, _vp, session  # noqa: F401 (fixture)

pytestmark = pytest.mark.blender


def test_moving_the_floor_reuses_suzannes_bvh(session, bpy_module):
    import raycast_core as rc
    if _backend() != "cpp":
        pytest.skip("BVH reuse is a C++ backend feature")
    bpy = bpy_module
    s = session("suzanne")
    settings = s.snapshot().settings.with_(samples=1)
    cam = _vp().camera_from_view(np.linalg.inv(_cam_matrix(bpy)), _proj(bpy, 160, 120), True, 160, 120)
    r = _vp().ProgressiveRender()
    snap = s.snapshot()
    g0 = r.start(lambda: s.scene_for(snap), cam, settings)
    assert r.wait(120) and r.error is None
    first = [st for g, _, _, st in r.reuse_log if g == g0]
    n = first[0]["blas_built"]
    assert n >= 2 and first[0]["blas_reused"] == 0
    assert all(st == {"blas_built": 0, "blas_reused": n} for st in first[1:])   # later passes: same scene

    floor = bpy.data.objects["Floor"]
    _edit(bpy, s, lambda: setattr(floor, "location", floor.location + type(floor.location)((0.25, -0.5, 0.1))))
    snap2 = s.snapshot()
    g1 = r.start(lambda: s.scene_for(snap2), cam, settings)
    assert r.wait(120) and r.error is None
    after = [st for g, _, _, st in r.reuse_log if g == g1]
    assert after[0] == {"blas_built": 1, "blas_reused": n - 1}, after
    scene2 = s.scene_for(snap2)
    np.testing.assert_array_equal(r.latest.image, rc.render(scene2, cam, settings).combined)

    # Build times on this scene (median of 5): single-level, two-level fresh, two-level reusing.
    def med(fn):
        ts = []
        for _ in range(5):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
        return sorted(ts)[2]
    from raycast_core.backend_cpp import CppTracer
    scene1 = s.scene_for(snap)
    prev = CppTracer(scene1, settings, two_level=True)
    single = med(lambda: CppTracer(scene2, settings))
    fresh = med(lambda: CppTracer(scene2, settings, two_level=True))
    reused = med(lambda: CppTracer(scene2, settings, reuse=prev))
    assert CppTracer(scene2, settings, reuse=prev).stats() == {"blas_built": 1, "blas_reused": n - 1}
    print(f"\nsuzanne.blend ({scene2.num_triangles:,} triangles), floor moved: tracer build "
          f"single-level {single * 1e3:.2f} ms, two-level fresh {fresh * 1e3:.2f} ms, "
          f"two-level reusing Suzanne's BVH {reused * 1e3:.2f} ms (saves {(fresh - reused) * 1e3:.2f} ms "
          f"vs fresh two-level, {(single - reused) * 1e3:.2f} ms vs single-level)")
