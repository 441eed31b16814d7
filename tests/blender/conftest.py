"""Fixtures for the Blender-side tests: bpy 5.0.1 in-process, the add-on registered once.

``blender_addon`` registers the add-on for the whole session; ``open_blend(name, pct)`` opens a
scene from blend_files/ with the NumPy reference backend at a small size; ``render_to_exr``
renders with the current engine and reads every pass of a 32-bit multilayer EXR back with
OpenImageIO, flipped to row 0 at the top like raycast_core's images.
"""
import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BLEND_DIR = os.path.join(ROOT, "blend_files")
SCENES = ["whitted", "cornell", "suzanne", "ortho", "portrait", "instancing", "diffuse_only",
          "glass_block", "far_origin", "spots"]


@pytest.fixture(scope="session")
def bpy_module():
    bpy = pytest.importorskip("bpy")
    if ROOT not in sys.path:
        sys.path.insert(0, ROOT)
    return bpy


@pytest.fixture(scope="session")
def blender_addon(bpy_module):
    import addon
    addon.register()
    yield addon
    addon.unregister()


@pytest.fixture
def open_blend(blender_addon, bpy_module):
    def _open(name, pct=20, backend="reference"):
        bpy_module.ops.wm.open_mainfile(filepath=os.path.join(BLEND_DIR, name + ".blend"))
        sc = bpy_module.context.scene
        sc.render.resolution_percentage = pct
        sc.whitted.backend = backend
        return sc
    return _open


def read_exr_passes(path):
    """{pass name: (H, W, C) float32 array, row 0 at the top} from a multilayer EXR."""
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(path)
    assert inp is not None, oiio.geterror()
    out = {}
    try:
        sub = 0
        while inp.seek_subimage(sub, 0):
            spec = inp.spec()
            px = np.asarray(inp.read_image(0, spec.nchannels, "float"))
            px = px.reshape(spec.height, spec.width, spec.nchannels)
            for c, ch in enumerate(spec.channelnames):
                parts = ch.split(".")            # ViewLayer.Pass.Channel
                key = parts[-2] if len(parts) >= 2 else "Combined"
                out.setdefault(key, []).append(px[..., c])
            sub += 1
    finally:
        inp.close()
    return {k: np.stack(v, -1) for k, v in out.items()}


@pytest.fixture
def render_to_exr(bpy_module, tmp_path):
    def _render(scene=None, name="render"):
        sc = scene or bpy_module.context.scene
        im = sc.render.image_settings
        if hasattr(im, "media_type"):                      # Blender 5.0: set the media type first
            im.media_type = "MULTI_LAYER_IMAGE"
        im.file_format = "OPEN_EXR_MULTILAYER"
        im.color_depth = "32"
        im.exr_codec = "ZIP"
        path = str(tmp_path / f"{name}.exr")
        sc.render.filepath = path
        bpy_module.ops.render.render(write_still=True)
        return read_exr_passes(path)
    return _render
