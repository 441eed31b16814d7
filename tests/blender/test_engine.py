"""The engine inside bpy 5.0.1: registration, every bundled scene, passes, border, animation,
bad scenes. Renders use the NumPy reference backend at small sizes (64x48 or less).

Pass equality is exact (tolerance 0): the engine writes raycast_core's float32 arrays into a
32-bit EXR and the test re-renders the engine's own export with the same deterministic code.
"""
import json

import numpy as np
import pytest

from blender_helpers import SCENES

pytestmark = pytest.mark.blender

# suzanne (16k subdivided triangles) is the slowest on the NumPy reference: render it smaller.
PCT = {"suzanne": 10}


def _engine():
    from addon.engine import WhittedRenderEngine
    return WhittedRenderEngine


def test_registration(blender_addon, bpy_module):
    bpy = bpy_module
    E = _engine()
    assert E.bl_idname == "WHITTED_RAYCASTER" and E.bl_label == "Whitted Raycaster"
    assert E.bl_use_shading_nodes_custom is False and E.bl_use_preview is True
    assert getattr(bpy.types, "WhittedRenderEngine", None) is E or E.is_registered
    for panel in ("RENDER_PT_format", "RENDER_PT_output", "DATA_PT_lens", "DATA_PT_EEVEE_light",
                  "EEVEE_MATERIAL_PT_surface", "EEVEE_WORLD_PT_surface"):
        assert "WHITTED_RAYCASTER" in getattr(bpy.types, panel).COMPAT_ENGINES, panel
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    sc.render.engine = "WHITTED_RAYCASTER"
    assert sc.whitted.samples == 1 and sc.whitted.backend == "cpp"
    # unregister/register round trip leaves everything usable (and unpatches panels)
    blender_addon.unregister()
    assert "WHITTED_RAYCASTER" not in bpy.types.RENDER_PT_format.COMPAT_ENGINES
    assert not hasattr(bpy.types.Scene, "whitted")
    blender_addon.register()
    assert "WHITTED_RAYCASTER" in bpy.types.RENDER_PT_format.COMPAT_ENGINES


@pytest.mark.parametrize("name", SCENES)
def test_scene_renders_with_our_engine(name, open_blend, render_to_exr, bpy_module):
    import raycast_core as rc
    sc = open_blend(name, PCT.get(name, 20))
    assert sc.render.engine == "WHITTED_RAYCASTER"       # the stored engine string survived
    sc["whitted_last_render"] = ""
    passes = render_to_exr(sc, name)
    E = _engine()
    marker = json.loads(sc["whitted_last_render"])         # our engine ran (EEVEE writes none)
    assert marker["frame"] == sc.frame_current and "error" not in marker
    assert marker["rays"]["camera"] == marker["width"] * marker["height"]
    assert marker["backend"] == "reference"
    ex = E.last_export
    ref = rc.render(ex.scene, ex.camera, ex.settings)
    h, w = ref.combined.shape[:2]
    assert (w, h) == (marker["width"], marker["height"])
    np.testing.assert_array_equal(passes["Combined"], ref.combined)
    np.testing.assert_array_equal(passes["Depth"][..., 0], ref.depth)
    np.testing.assert_array_equal(passes["Normal"], ref.normal)
    np.testing.assert_array_equal(passes["IndexOB"][..., 0], ref.object_index)
    hit = ref.object_id >= 0
    assert hit.mean() > 0.3, "the camera should see the scene"
    assert np.all(np.isfinite(ref.combined)) and ref.combined[hit, :3].max() > 0.05


def test_report_and_warnings(open_blend, bpy_module):
    bpy = bpy_module
    sc = open_blend("diffuse_only", 10)
    mat = bpy.data.materials["Red"]
    toon = mat.node_tree.nodes.new("ShaderNodeBsdfToon")
    toon.name = "MyToon"
    out = next(n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeOutputMaterial")
    mat.node_tree.links.new(toon.outputs[0], out.inputs["Surface"])
    bpy.ops.render.render()
    info = _engine().last_render
    assert "error" not in info
    assert any("MyToon" in w and "Red" in w for w in info["warnings"]), info["warnings"]
    text = info["report"]
    assert "reflection" in text and "Mrays/s" in text and "MyToon" in text
    # the planner switched reflection/refraction off: nothing specular in this scene
    assert info["rays"]["reflection"] == 0 and info["rays"]["refraction"] == 0


def test_render_border_renders_only_the_window(open_blend, render_to_exr):
    sc = open_blend("whitted", 20)                       # 64 x 48
    full = render_to_exr(sc, "full")["Combined"]
    r = sc.render
    r.use_border, r.use_crop_to_border = True, True
    r.border_min_x, r.border_max_x, r.border_min_y, r.border_max_y = 0.25, 0.75, 0.125, 0.625
    part = render_to_exr(sc, "border")["Combined"]
    info = _engine().last_render
    x0, y0, x1, y1 = info["border"]                       # rows from the top
    assert (x0, x1) == (16, 48) and (y0, y1) == (48 - 30, 48 - 6)
    assert part.shape[:2] == (y1 - y0, x1 - x0)
    assert info["rays"]["camera"] == (x1 - x0) * (y1 - y0)
    # the cropped camera's rays equal the full camera's up to rounding (~1e-16 relative): the
    # pixel values agree to float32 noise except where a ray grazes an edge
    window = full[y0:y1, x0:x1]
    close = np.isclose(part, window, rtol=1e-4, atol=1e-5).all(-1)
    assert close.mean() > 0.99, close.mean()


def test_animation_exports_every_frame(open_blend, bpy_module, tmp_path):
    bpy = bpy_module
    sc = open_blend("whitted", 10)
    sc.render.image_settings.file_format = "PNG"
    sc.render.filepath = str(tmp_path / "anim_")
    seen = []

    def record(scene, *args):
        seen.append((scene.frame_current, dict(_engine().last_render)))
    bpy.app.handlers.render_post.append(record)
    try:
        bpy.ops.render.render(animation=True)
    finally:
        bpy.app.handlers.render_post.remove(record)
    frames = [f for f, _ in seen]
    assert frames == [1, 2]
    assert [m["frame"] for _, m in seen] == [1, 2]
    assert (tmp_path / "anim_0001.png").exists() and (tmp_path / "anim_0002.png").exists()
    # the glass sphere moves between the keys: frame 2's export differs
    from PIL import Image
    a = np.asarray(Image.open(tmp_path / "anim_0001.png"), float)
    b = np.asarray(Image.open(tmp_path / "anim_0002.png"), float)
    assert np.abs(a - b).max() > 50


def _render_expect_error(bpy, text):
    E = _engine()
    E.last_render = {}
    try:
        bpy.ops.render.render()
    except RuntimeError as e:               # the operator turns an ERROR report into this
        assert text in str(e), str(e)
    assert text in E.last_render.get("error", ""), E.last_render


def test_bad_scene_nan_vertices(open_blend, bpy_module):
    sc = open_blend("diffuse_only", 10)
    me = bpy_module.data.objects["Cube"].data
    co = np.zeros(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    co[4] = np.nan
    me.vertices.foreach_set("co", co)
    me.update()
    _render_expect_error(bpy_module, "NaN")


def test_bad_scene_empty(open_blend, bpy_module):
    bpy = bpy_module
    sc = open_blend("diffuse_only", 10)
    for ob in [o for o in sc.objects if o.type == "MESH"]:
        bpy.data.objects.remove(ob)
    _render_expect_error(bpy, "nothing to render")


def test_bad_scene_zero_ortho_scale(open_blend, bpy_module):
    sc = open_blend("ortho", 10)
    sc.camera.data.ortho_scale = 0.0       # Blender's hard minimum is 0
    _render_expect_error(bpy_module, "orthographic scale must be > 0")


def test_bad_scene_no_camera(open_blend, bpy_module):
    from addon.export import ExportError, export_scene
    sc = open_blend("whitted", 10)
    sc.camera = None
    with pytest.raises(RuntimeError, match="camera"):       # Blender refuses before the engine
        bpy_module.ops.render.render()
    with pytest.raises(ExportError, match="no active camera"):
        export_scene(bpy_module.context.evaluated_depsgraph_get())


@pytest.mark.parametrize("name", ["whitted", "cornell"])
def test_cpp_backend_in_blender_agrees_with_reference(name, open_blend, render_to_exr):
    """With the compiled core importable, the engine uses it (marker says cpp) and its Combined
    pass matches the NumPy reference of the same export: both follow docs/core-api.md in
    float32, so they may differ by rounding; a pixel may differ more where a ray grazes an edge
    or a shadow boundary (allow 0.5 % of pixels)."""
    import raycast_core as rc
    from addon.engine import cpp_backend_error
    why = cpp_backend_error()
    if why is not None:
        pytest.skip(f"C++ core not importable: {why}")
    sc = open_blend(name, 20, backend="cpp")
    passes = render_to_exr(sc, name)
    marker = _engine().last_render
    assert marker["backend"] == "cpp" and "error" not in marker
    ex = _engine().last_export
    ref = rc.render(ex.scene, ex.camera, ex.settings.with_(backend="reference"))
    close = np.isclose(passes["Combined"], ref.combined, rtol=1e-3, atol=1e-4).all(-1)
    assert close.mean() > 0.995, close.mean()
    np.testing.assert_array_equal(passes["IndexOB"][..., 0], ref.object_index)
