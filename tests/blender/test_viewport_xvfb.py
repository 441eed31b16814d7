"""The Rendered viewport in a real window: Debian's Blender 3.4.1 (full UI, software OpenGL) under
xvfb-run, our add-on enabled from the repository (NumPy reference backend there: the cp311
extension does not load in 3.4, so the viewport uses Pixel Size 8 and the F12 render 50 %).

A script inside Blender switches the 3D viewport of whitted.blend to Rendered shading in camera
view, waits for the progressive passes, screenshots the window after a camera move and after a
material edit, renders the same view with F12 (``write_still``), then navigates the viewport
(perspective, not the camera). It writes timings and the camera frame's window rectangle to JSON.

Comparison (loose on purpose): the viewport draws Pixel Size 8 pixels stretched over the frame,
the display shader quantises to 8 bits and the frame's size in the window differs from the render
resolution, so pixels cannot match one by one; the MEAN colour over the camera frame must agree
within 12 levels per channel (the material edit alone moves it by > 20). If the display transform
were skipped (linear values drawn as sRGB), the mean would be far darker (> 30 levels).
"""
import json
import os
import shutil
import subprocess

import numpy as np
import pytest

from blender_helpers import BLEND_DIR, ROOT

pytestmark = [pytest.mark.blender, pytest.mark.slow,
              pytest.mark.skipif(shutil.which("blender") is None or shutil.which("xvfb-run") is None,
                                 reason="needs Debian's blender and xvfb-run")]

SCRIPT = r'''
import bpy, json, os, sys, time
OUT = os.environ["WHITTED_OUT"]
from addon import engine as E
info = {"events": [], "previews": 0}
t_start = time.perf_counter()
state = {"step": 0, "t": None, "gen": None}

def log(*a):
    print("XVFB:", *a, flush=True)

def v3d():
    for win in bpy.context.window_manager.windows:
        for area in win.screen.areas:
            if area.type == "VIEW_3D":
                return win, area, next(r for r in area.regions if r.type == "WINDOW")

def frame_rect(area, region):
    rv3d = area.spaces.active.region_3d
    sc = bpy.context.scene
    cam = sc.camera
    import mathutils
    P = rv3d.perspective_matrix @ cam.matrix_world
    xs, ys = [], []
    for v in cam.data.view_frame(scene=sc):
        p = P @ mathutils.Vector((v.x, v.y, v.z, 1.0))
        xs.append((p.x / p.w + 1) * 0.5 * region.width + region.x)
        ys.append((p.y / p.w + 1) * 0.5 * region.height + region.y)
    return [min(xs), min(ys), max(xs), max(ys)]        # window pixels, from the bottom

def shot(name):
    win, area, region = v3d()
    path = os.path.join(OUT, name + ".png")
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.screen.screenshot(filepath=path, check_existing=False)
    info[name] = {"frame": frame_rect(area, region), "window": [win.width, win.height],
                  "viewport": dict(E.VIEWPORT_INFO)}
    log("shot", name, info[name]["viewport"].get("label"))

def wait_final(label):
    """True once the newest frame is final and belongs to a render started after state['t']."""
    vi = E.VIEWPORT_INFO
    now = time.perf_counter()
    if state["gen"] is None:
        state["gen"] = vi.get("generation", 0)
    hist = [h for h in vi.get("history", []) if h[0] > state["gen"]]
    if vi.get("final") and vi.get("generation", 0) > state["gen"] and hist:
        first = hist[0][2]
        info["events"].append({"what": label, "first_pixels_s": first,
                               "full_quality_s": hist[-1][2], "passes": hist,
                               "wall_since_edit_s": now - state["t"]})
        state["gen"] = vi["generation"]
        return True
    return False

def step():
    s = state["step"]
    try:
        win, area, region = v3d()
        space = area.spaces.active
        sc = bpy.context.scene
        if s == 0:
            sc.render.preview_pixel_size = "8"
            sc.render.resolution_percentage = 50
            sc.whitted.samples = 1
            space.region_3d.view_perspective = "CAMERA"
            space.overlay.show_overlays = False
            for a in win.screen.areas:                  # material slots -> preview icons
                if a.type == "PROPERTIES":
                    bpy.context.view_layer.objects.active = bpy.data.objects["CheckerFloor"]
                    a.spaces.active.context = "MATERIAL"
            state["t"], state["gen"] = time.perf_counter(), 0
            space.shading.type = "RENDERED"
            state["step"] = 1
        elif s == 1 and wait_final("switch to Rendered"):
            shot("rendered")
            cam = bpy.data.objects["Camera"]
            cam.location.x += 0.6                         # move the scene camera
            state["t"] = time.perf_counter()
            state["step"] = 2
        elif s == 2 and wait_final("camera move"):
            shot("camera_moved")
            m = bpy.data.materials["CheckerRed"]
            node = next(n for n in m.node_tree.nodes if n.inputs.get("Color") or n.inputs.get("Base Color"))
            (node.inputs.get("Color") or node.inputs.get("Base Color")).default_value = (0.05, 0.2, 0.9, 1)
            state["t"] = time.perf_counter()
            state["step"] = 3
        elif s == 3 and wait_final("material edit"):
            shot("material_edit")
            sc.render.filepath = os.path.join(OUT, "final.png")
            sc.render.image_settings.file_format = "PNG"
            t = time.perf_counter()
            bpy.ops.render.render(write_still=True)
            info["final_render_s"] = time.perf_counter() - t
            info["final_size"] = [sc.render.resolution_x * sc.render.resolution_percentage // 100,
                                  sc.render.resolution_y * sc.render.resolution_percentage // 100]
            r3 = space.region_3d
            r3.view_perspective = "PERSP"                # navigate: orbit the viewport
            from mathutils import Euler
            r3.view_rotation = Euler((1.1, 0.0, 0.6)).to_quaternion()
            r3.view_distance = 12.0
            state["t"] = time.perf_counter()
            state["step"] = 4
        elif s == 4 and wait_final("viewport orbit"):
            shot("orbit")
            info["last_preview"] = getattr(E.WhittedRenderEngine, "last_preview", None)
            state["step"] = 5
        elif s == 5:
            info["total_s"] = time.perf_counter() - t_start
            with open(os.path.join(OUT, "info.json"), "w") as f:
                json.dump(info, f, indent=1, default=str)
            bpy.ops.wm.quit_blender()
            return None
    except Exception as e:
        import traceback
        traceback.print_exc()
        info["error"] = f"{type(e).__name__}: {e}"
        with open(os.path.join(OUT, "info.json"), "w") as f:
            json.dump(info, f, indent=1, default=str)
        bpy.ops.wm.quit_blender()
        return None
    if time.perf_counter() - t_start > 240:
        info["error"] = f"timeout in step {s}"
        state["step"] = 5
    return 0.1

bpy.app.timers.register(step, first_interval=1.0)
'''


def _mean(img, rect, H):
    """Mean RGB over a window rectangle given from the bottom (x0, y0, x1, y1), inset by 3 px."""
    x0, y0, x1, y1 = (int(round(v)) for v in rect)
    return img[H - y1 + 3:H - y0 - 3, x0 + 3:x1 - 3, :3].reshape(-1, 3).mean(0)


def test_rendered_viewport_in_a_real_window(tmp_path):
    from PIL import Image
    shutil.copy(os.path.join(BLEND_DIR, "whitted.blend"), tmp_path / "whitted.blend")
    (tmp_path / "probe.py").write_text(SCRIPT)
    out = tmp_path / "out"
    out.mkdir()
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1000x700x24", "blender", "--factory-startup",
           "--window-geometry", "0", "0", "1000", "700", str(tmp_path / "whitted.blend"),
           "--python", os.path.join(ROOT, "addon", "enable_from_repo.py"),
           "--python", str(tmp_path / "probe.py")]
    env = dict(os.environ, WHITTED_OUT=str(out))
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=400, cwd=tmp_path, env=env)
    keep = os.environ.get("WHITTED_XVFB_KEEP")
    if keep:                                   # copy the screenshots out for a human to look at
        shutil.copytree(out, keep, dirs_exist_ok=True)
    assert (out / "info.json").exists(), p.stdout[-3000:] + p.stderr[-3000:]
    info = json.loads((out / "info.json").read_text())
    assert "error" not in info, (info, p.stdout[-3000:])
    for ev in info["events"]:
        print(f"\n{ev['what']}: first pixels {ev['first_pixels_s'] * 1e3:.0f} ms, full quality "
              f"{ev['full_quality_s'] * 1e3:.0f} ms after the render started "
              f"({ev['wall_since_edit_s']:.2f} s after the edit, with UI polling)")
        assert [h[1] for h in ev["passes"]] == ["1/8", "1/2", "full"]
    assert [e["what"] for e in info["events"]] == ["switch to Rendered", "camera move",
                                                    "material edit", "viewport orbit"]
    imgs = {k: np.asarray(Image.open(out / f"{k}.png").convert("RGB"), float)
            for k in ("rendered", "camera_moved", "material_edit", "orbit")}
    final = np.asarray(Image.open(out / "final.png").convert("RGB"), float)
    H = imgs["rendered"].shape[0]
    means = {k: _mean(v, info[k]["frame"], H) for k, v in imgs.items() if k != "orbit"}
    ref = final.reshape(-1, 3).mean(0)
    print("mean RGB in the camera frame:", {k: np.round(v, 1).tolist() for k, v in means.items()},
          "final render:", np.round(ref, 1).tolist())
    assert np.abs(means["material_edit"] - ref).max() < 12, (means, ref)
    assert np.abs(means["material_edit"] - means["camera_moved"]).max() > 20   # the edit shows
    assert np.abs(imgs["rendered"] - imgs["camera_moved"]).mean() > 2          # the move shows
    assert np.abs(imgs["orbit"] - imgs["material_edit"]).mean() > 2
    assert "WHITTED_RAYCASTER_PREVIEW:" in p.stdout      # material icons were rendered by us
