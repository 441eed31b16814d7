"""Writing and reading images with OpenImageIO.

``write_image(path, image)``: image (H, W, C) float32, row 0 at the top, linear values. EXR files
keep the floats; 8-bit formats (PNG, JPEG) get the sRGB transfer curve and clamping, for viewing.
``read_image(path) -> (H, W, C) float32``.
"""
from __future__ import annotations

import numpy as np


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    x = np.clip(np.asarray(x, np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def write_image(path: str, image: np.ndarray) -> None:
    import OpenImageIO as oiio
    img = np.ascontiguousarray(image, np.float32)
    if img.ndim == 2:
        img = img[:, :, None]
    h, w, c = img.shape
    path = str(path)
    is_float = path.lower().endswith((".exr", ".hdr", ".tif", ".tiff"))
    if not is_float:
        data = img.copy()
        data[..., :min(3, c)] = linear_to_srgb(data[..., :min(3, c)])
        data = np.clip(np.round(data * 255.0), 0, 255).astype(np.uint8)
        fmt = oiio.UINT8
    else:
        data, fmt = img, oiio.FLOAT
    out = oiio.ImageOutput.create(path)
    if out is None:
        raise OSError(f"OpenImageIO cannot write {path}: {oiio.geterror()}")
    spec = oiio.ImageSpec(w, h, c, fmt)
    if not out.open(path, spec):
        raise OSError(f"cannot open {path} for writing: {out.geterror()}")
    ok = out.write_image(data)
    out.close()
    if not ok:
        raise OSError(f"writing {path} failed: {out.geterror()}")


def read_image(path: str) -> np.ndarray:
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise OSError(f"cannot read {path}: {oiio.geterror()}")
    data = inp.read_image(format=oiio.FLOAT)
    inp.close()
    return np.asarray(data, np.float32)
