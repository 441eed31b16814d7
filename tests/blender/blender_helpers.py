"""Shared constants and helpers for the Blender-side tests (a module, not conftest, so that
``from blender_helpers import ...`` cannot pick up another directory's conftest)."""
import os

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BLEND_DIR = os.path.join(ROOT, "blend_files")
SCENES = ["whitted", "cornell", "suzanne", "ortho", "portrait", "instancing", "diffuse_only",
          "glass_block", "far_origin", "spots"]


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
