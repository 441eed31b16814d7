"""Fixtures for the Blender-side tests: bpy 5.0.1 in-process, the add-on registered once.

``blender_addon`` registers the add-on for the whole session; ``open_blend(name, pct)`` opens a
scene from blend_files/ with the NumPy reference backend at a small size; ``render_to_exr``
renders with the current engine and reads every pass of a 32-bit multilayer EXR back with
OpenImageIO (row 0 at the top: EXR order, as in raycast_core).
"""
import math
import os
import sys

import pytest

from blender_helpers import BLEND_DIR, ROOT, read_exr_passes  # noqa: F401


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


@pytest.fixture
def empty_scene(blender_addon, bpy_module):
    """Factory settings without objects, our engine, and a camera at (0, -10, 0) looking along +Y."""
    bpy = bpy_module
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    sc.render.engine = "WHITTED_RAYCASTER"
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    sc.collection.objects.link(cam)
    cam.location = (0, -10, 0)
    cam.rotation_euler = (math.pi / 2, 0, 0)
    sc.camera = cam
    return sc
