"""Command line: render a bundled bpy-free scene and write the image.

    python -m raycast_core [--scene whitted|diffuse] [--width 640 --height 480] [--samples 1]
                           [--backend cpp|reference] [--out out/whitted.png]

Writes the PNG (sRGB, for viewing) and an EXR of the linear Combined pass beside it, and prints the
effect plan, the ray statistics and the render time.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

from . import demo_scenes
from .backends import tracer_class
from .image_io import write_image
from .renderer import render
from .settings import RenderSettings

SCENES = {"whitted": demo_scenes.whitted_scene, "diffuse": demo_scenes.diffuse_scene}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m raycast_core", description=__doc__.split("\n")[0])
    ap.add_argument("--scene", choices=sorted(SCENES), default="whitted")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--samples", type=int, default=1)
    ap.add_argument("--backend", choices=("cpp", "reference"), default="cpp")
    ap.add_argument("--precision", choices=("float32", "float64"), default="float32")
    ap.add_argument("--out", default="out/whitted.png")
    args = ap.parse_args(argv)
    scene, camera = SCENES[args.scene](args.width, args.height)
    settings = RenderSettings(samples=args.samples, backend=args.backend, precision=args.precision)
    t0 = time.perf_counter()
    tracer_class(settings.backend)            # the one-off import (an editable build re-checks here)
    t_import = time.perf_counter() - t0
    t0 = time.perf_counter()
    result = render(scene, camera, settings)
    elapsed = time.perf_counter() - t0
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    write_image(args.out, result.combined)
    write_image(os.path.splitext(args.out)[0] + ".exr", result.combined)
    print(f"scene '{args.scene}' {args.width}x{args.height}, {settings.samples} spp, "
          f"{args.backend} backend: {elapsed * 1e3:.0f} ms (plus {t_import * 1e3:.0f} ms one-off "
          f"backend import)")
    print("effect plan:\n" + result.plan.describe())
    print(result.stats.as_text())
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
