"""The Rendered viewport's update logic in background mode (bpy 5.0.1): which objects get
re-exported after which edit, the viewport camera, the progressive worker, previews, no ``gpu``.

Edits go through Blender's real depsgraph: a ``depsgraph_update_post`` handler turns
``depsgraph.updates`` into ``UpdateRecord``s (what ``view_update`` sees), then the session syncs.
"""
import dataclasses
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from blender_helpers import ROOT

pytestmark = pytest.mark.blender


def _vp():
    from addon import viewport
    return viewport


def _backend():
    from addon.engine import cpp_backend_error
    return "cpp" if cpp_backend_error() is None else "reference"


@pytest.fixture
def session(open_blend, bpy_module):
    bpy = bpy_module

    def make(name="whitted"):
        open_blend(name, 20)
        s = _vp().ViewportSession(bpy.app.version, _backend())
        log = s.sync(bpy.context.evaluated_depsgraph_get())
        assert log.full
        return s
    return make


def _edit(bpy, session, fn):
    """Applies fn, lets the depsgraph evaluate, syncs the session with the recorded updates."""
    records = []

    def handler(scene, depsgraph):
        records.extend(_vp().records_from_updates(depsgraph.updates))
    bpy.app.handlers.depsgraph_update_post.append(handler)
    try:
        fn()
        bpy.context.view_layer.update()
    finally:
        bpy.app.handlers.depsgraph_update_post.remove(handler)
    return session.sync(bpy.context.evaluated_depsgraph_get(), records)


def _only(log, **expected):
    """Every re-export category of the log is empty except the expected ones (exact sets)."""
    d = log.as_dict()
    for k in ("mesh_reads", "transforms", "materials", "lights", "added", "removed"):
        assert set(d[k]) == set(expected.get(k, ())), (k, d)
    assert d["world"] == expected.get("world", False) and not d["full"], d


def _same_as_export(bpy, s):
    """The incrementally built scene equals a fresh full export of the same depsgraph."""
    from addon.export import export_scene
    built = s.scene_for(s.snapshot())
    ref = export_scene(bpy.context.evaluated_depsgraph_get(), bpy.context.scene).scene
    for f in ("positions", "triangles", "corner_normals", "tri_material", "tri_object",
              "sphere_center", "sphere_radius", "world_color", "object_visibility"):
        np.testing.assert_array_equal(getattr(built, f), getattr(ref, f), err_msg=f)
    for f in ("kind", "color", "ior", "emission"):
        np.testing.assert_array_equal(getattr(built.materials, f), getattr(ref.materials, f))
    for f in ("kind", "position", "direction", "radiance"):
        np.testing.assert_array_equal(getattr(built.lights, f), getattr(ref.lights, f))
    return built


def test_move_object_retransforms_only_it(session, bpy_module):
    bpy = bpy_module
    s = session()
    before = s.serial
    floor = bpy.data.objects["CheckerFloor"]
    arrays = s.snapshot().entries
    log = _edit(bpy, s, lambda: setattr(floor, "location", (0.3, 2.0, 0.0)))
    _only(log, transforms={"CheckerFloor"})
    assert s.serial == before + 1
    # the object-space arrays are the cached ones (not re-read), only the matrix changed
    old = {e.name: e for e in arrays}
    new = {e.name: e for e in s.snapshot().entries}
    assert new["CheckerFloor"].arrays is old["CheckerFloor"].arrays
    assert new["MirrorSphere"] is old["MirrorSphere"] and new["PointLight"] is old["PointLight"]
    _same_as_export(bpy, s)


def test_edit_material_converts_only_materials(session, bpy_module):
    bpy = bpy_module
    s = session()
    mat = bpy.data.materials["CheckerRed"]
    node = next(n for n in mat.node_tree.nodes if n.inputs.get("Color") or n.inputs.get("Base Color"))
    sock = node.inputs.get("Color") or node.inputs.get("Base Color")
    log = _edit(bpy, s, lambda: setattr(sock, "default_value", (0.1, 0.9, 0.2, 1.0)))
    _only(log, materials={"CheckerRed"})
    built = _same_as_export(bpy, s)
    i = built.materials.names.index("CheckerRed")
    np.testing.assert_allclose(built.materials.color[i], (0.1, 0.9, 0.2), rtol=1e-6)


def test_edit_light_and_world(session, bpy_module):
    bpy = bpy_module
    s = session()
    light = bpy.data.objects["PointLight"]
    _only(_edit(bpy, s, lambda: setattr(light.data, "energy", light.data.energy * 2)),
          lights={"PointLight"})
    _only(_edit(bpy, s, lambda: setattr(light, "location", (1.0, -2.0, 6.0))),
          lights={"PointLight"})
    world = bpy.context.scene.world
    bg = next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeBackground")
    _only(_edit(bpy, s, lambda: setattr(bg.inputs["Strength"], "default_value", 0.25)),
          world=True)
    _same_as_export(bpy, s)


def test_add_delete_and_edit_geometry(session, bpy_module):
    bpy = bpy_module
    s = session()

    def add():
        me = bpy.data.meshes.new("NewMesh")
        me.from_pydata([(0, 0, 0.5), (1, 0, 0.5), (0, 1, 0.5)], [], [(0, 1, 2)])
        bpy.context.scene.collection.objects.link(bpy.data.objects.new("NewOb", me))
    _only(_edit(bpy, s, add), added={"NewOb"}, mesh_reads={"NewOb"})
    n_tri = s.scene_for(s.snapshot()).num_triangles
    _same_as_export(bpy, s)

    def move_vertex():
        me = bpy.data.objects["NewOb"].data
        me.vertices[0].co.z = 0.7
        me.update()
    _only(_edit(bpy, s, move_vertex), mesh_reads={"NewOb"})
    assert s.scene_for(s.snapshot()).positions[:, 2].max() == pytest.approx(0.7, abs=1e-6)
    _only(_edit(bpy, s, lambda: bpy.data.objects.remove(bpy.data.objects["NewOb"])),
          removed={"NewOb"})
    assert s.scene_for(s.snapshot()).num_triangles == n_tri - 1
    _same_as_export(bpy, s)
    # nothing changed: nothing re-exported, same scene object (no rebuild)
    serial = s.serial
    built = s.scene_for(s.snapshot())
    assert not _edit(bpy, s, lambda: None).changed and s.serial == serial
    assert s.scene_for(s.snapshot()) is built


def test_moving_an_instancer_keeps_the_instanced_meshes(session, bpy_module):
    bpy = bpy_module
    s = session("instancing")
    inst = bpy.data.objects["Inst11"]
    log = _edit(bpy, s, lambda: setattr(inst, "location", inst.location + type(inst.location)((0, 0, 0.5))))
    assert log.transforms and all(n.startswith("Inst11/") for n in log.transforms), log.as_dict()
    assert not log.mesh_reads and not log.added and not log.removed
    _same_as_export(bpy, s)
    floor = next(e for e in s.snapshot().entries if e.name == "Floor")
    cached = floor.world_cache["world"]                 # filled by the build above
    _edit(bpy, s, lambda: setattr(inst, "location", inst.location * 1.01))
    _same_as_export(bpy, s)
    floor2 = next(e for e in s.snapshot().entries if e.name == "Floor")
    assert floor2 is floor and floor2.world_cache["world"] is cached    # not re-transformed


def _point_rays_hit(cam, V, P, W, H, rng):
    """Random world points in the view volume: the ray through their projected pixel passes
    through them (the camera has exactly the projection's rays)."""
    PV = np.asarray(P) @ np.asarray(V)
    inv = np.linalg.inv(PV)
    ndc = np.c_[rng.uniform(-0.9, 0.9, (50, 2)), rng.uniform(-0.8, 0.9, 50), np.ones(50)]
    pts = ndc @ inv.T
    pts = pts[:, :3] / pts[:, 3:]
    px, py = (ndc[:, 0] + 1) * 0.5 * W, (1 - ndc[:, 1]) * 0.5 * H
    rays = cam.generate_rays(px, py)
    rel = pts - rays.origins
    t = np.einsum("ij,ij->i", rel, rays.directions)
    assert np.all(t > rays.tmin) and np.all(t < rays.tmax)
    miss = np.linalg.norm(rel - t[:, None] * rays.directions, axis=1)
    assert miss.max() < 1e-9 * max(1.0, np.abs(pts).max()), miss.max()


def test_camera_from_view_matches_projection():
    vp = _vp()
    rng = np.random.default_rng(3)
    V = np.eye(4)
    V[:3, :3] = np.linalg.qr(rng.normal(size=(3, 3)))[0] * np.sign(1)
    if np.linalg.det(V[:3, :3]) < 0:
        V[:3, 0] *= -1
    V[:3, 3] = (0.3, -1.0, -7.0)
    n, f, W, H = 0.05, 200.0, 160, 90
    l, r, b, t = -0.03, 0.05, -0.02, 0.025                 # off-centre frustum (camera view)
    P = np.array([[2 * n / (r - l), 0, (r + l) / (r - l), 0], [0, 2 * n / (t - b), (t + b) / (t - b), 0],
                  [0, 0, -(f + n) / (f - n), -2 * f * n / (f - n)], [0, 0, -1, 0]])
    cam = vp.camera_from_view(V, P, True, W, H)
    _point_rays_hit(cam, V, P, W, H, rng)
    assert cam.clip_start == pytest.approx(n) and cam.clip_end == pytest.approx(f)
    n, f, l, r, b, t = -50.0, 50.0, -4.0, 3.0, -1.5, 2.4375   # ortho, aspect 16:9, near < 0
    P = np.array([[2 / (r - l), 0, 0, -(r + l) / (r - l)], [0, 2 / (t - b), 0, -(t + b) / (t - b)],
                  [0, 0, -2 / (f - n), -(f + n) / (f - n)], [0, 0, 0, 1]])
    cam = vp.camera_from_view(V, P, False, W, H)
    _point_rays_hit(cam, V, P, W, H, rng)


@pytest.mark.parametrize("name", ["whitted", "ortho"])
def test_camera_view_equals_the_scene_camera(name, open_blend, bpy_module):
    """Camera view: view_matrix = camera^-1 and window_matrix = calc_matrix_camera give the
    export's camera rays (so the viewport's camera view and F12 render agree)."""
    bpy = bpy_module
    sc = open_blend(name, 20)
    from addon.export import export_scene
    dg = bpy.context.evaluated_depsgraph_get()
    ref = export_scene(dg, sc).camera
    cam_ob = sc.camera.evaluated_get(dg)
    V = np.array(cam_ob.matrix_world.inverted())
    P = np.array(cam_ob.calc_matrix_camera(dg, x=ref.width, y=ref.height))
    cam = _vp().camera_from_view(V, P, sc.camera.data.type == "PERSP", ref.width, ref.height)
    px, py = ref.pixel_centers()
    a, b = ref.generate_rays(px, py), cam.generate_rays(px, py)
    np.testing.assert_allclose(b.directions, a.directions, atol=1e-6)
    rel = b.origins - a.origins                      # ortho: moved back along the ray only
    off = rel - np.einsum("ij,ij->i", rel, a.directions)[:, None] * a.directions
    assert np.abs(off).max() < 1e-5


def test_progressive_passes_and_cancel(session, bpy_module):
    import raycast_core as rc
    s = session()
    snap = s.snapshot()
    settings = snap.settings.with_(samples=4)
    cam = _vp().camera_from_view(np.linalg.inv(_cam_matrix(bpy_module)),
                                 _proj(bpy_module, 320, 240), True, 320, 240)
    frames = []
    r = _vp().ProgressiveRender(on_frame=frames.append)
    t0 = time.perf_counter()
    gen = r.start(lambda: s.scene_for(snap), cam, settings)
    assert r.wait(120)
    labels = [lab for g, lab, _ in r.history if g == gen]
    assert labels == ["1/8", "1/2", "full", "4 spp"]
    first = next(f for f in frames if not f.partial)
    assert first.image.shape == (30, 40, 4) and first.label == "1/8"
    assert r.latest.final and r.latest.image.shape == (240, 320, 4)
    ref = rc.render(s.scene_for(snap), cam, settings)
    np.testing.assert_array_equal(r.latest.image, ref.combined)
    print("\npasses (s since start):", [(lab, round(t, 3)) for g, lab, t in r.history])
    print(f"viewport 320x240 on {settings.backend}: first pixels {first.seconds * 1e3:.1f} ms, "
          f"full quality {r.latest.seconds * 1e3:.1f} ms (wall {time.perf_counter() - t0:.2f} s)")
    if settings.backend == "cpp":
        assert first.seconds < 0.1
    # a new start cancels the in-flight render: generation 1 never reaches its final pass
    frames.clear()
    g1 = r.start(lambda: s.scene_for(snap), cam, settings.with_(samples=64))
    time.sleep(0.02)
    g2 = r.start(lambda: s.scene_for(snap), dataclasses.replace(cam, width=64, height=48),
                 settings)
    assert r.wait(120)
    assert not any(f.generation == g1 and f.final for f in frames)
    assert r.latest.generation == g2 and r.latest.final and r.latest.image.shape == (48, 64, 4)


def _cam_matrix(bpy):
    return np.array(bpy.context.scene.camera.matrix_world)


def _proj(bpy, w, h):
    dg = bpy.context.evaluated_depsgraph_get()
    return np.array(bpy.context.scene.camera.evaluated_get(dg).calc_matrix_camera(dg, x=w, y=h))


class _FakeRect:
    def foreach_set(self, a):
        self.data = np.array(a)


class _FakePass:
    channels = 4

    def __init__(self):
        self.rect = _FakeRect()


class _FakeEngine:
    """Just enough of RenderEngine for preview.render_preview (Blender's own preview job does
    not run in background mode; the real preview is exercised by test_viewport_xvfb)."""
    is_preview = True
    camera_override = None

    def __init__(self):
        self.p = _FakePass()

    def begin_result(self, x, y, w, h):
        self.size = (w, h)
        return type("R", (), {"layers": [type("L", (), {"passes": {"Combined": self.p}})()]})()

    def end_result(self, result, cancel=False):
        self.cancelled = cancel

    def test_break(self):
        return False


def test_preview_renders_small_and_fast(open_blend, bpy_module):
    from addon import preview
    open_blend("whitted", 20)
    eng = _FakeEngine()
    preview.render_preview(eng, bpy_module.context.evaluated_depsgraph_get())
    info = _FakeEngine.last_preview
    assert "error" not in info and not eng.cancelled, info
    w, h = eng.size
    img = eng.p.rect.data.reshape(h, w, 4)
    assert info["samples"] == (4 if info["backend"] == "cpp" else 1)
    assert img[..., :3].max() > 0.05 and np.isfinite(img).all()


def test_gpu_is_not_imported_by_the_addon(tmp_path):
    """bpy itself imports ``gpu``; the add-on must not (import, register, render, viewport
    sync, preview): an import hook records any gpu/gpu_extras import made from addon code."""
    code = f"""
import builtins, sys
sys.path.insert(0, {ROOT!r})
seen = []
real = builtins.__import__
def hook(name, globals=None, *a, **k):
    if name.split('.')[0] in ('gpu', 'gpu_extras', 'bgl') and (globals or {{}}).get('__name__', '').startswith('addon'):
        seen.append(name)
    return real(name, globals, *a, **k)
builtins.__import__ = hook
import bpy, addon
addon.register()
bpy.ops.wm.open_mainfile(filepath={os.path.join(ROOT, 'blend_files', 'whitted.blend')!r})
bpy.context.scene.render.resolution_percentage = 10
bpy.ops.render.render()
from addon import viewport
s = viewport.ViewportSession(bpy.app.version)
s.sync(bpy.context.evaluated_depsgraph_get())
s.scene_for(s.snapshot())
assert bpy.app.background
print('GPU_IMPORTS', seen, 'gpu_extras' in sys.modules)
"""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    line = next((x for x in p.stdout.splitlines() if x.startswith("GPU_IMPORTS")), None)
    assert line == "GPU_IMPORTS [] False", p.stdout[-2000:] + p.stderr[-2000:]
