"""Builds the two add-on packages into dist/.

    .venv/bin/python scripts/build_addon.py [--skip-wheel]

Outputs:
* dist/whitted_raycaster-<version>-legacy.zip  for Blender 3.x-4.1 (Preferences > Add-ons >
  Install): the ``addon/`` package as ``whitted_raycaster/`` with bl_info, plus raycast_core's
  pure-Python sources vendored in ``whitted_raycaster/vendor/`` (the engine then uses the NumPy
  reference backend; the compiled core is cp311 and only matches Python 3.11 Blenders).
* dist/whitted_raycaster-<version>-linux-x64.zip  a 4.2+ extension (``blender_manifest.toml``
  at the root) that bundles a cp311 wheel of raycast_core built with
  ``pip wheel --no-build-isolation --no-deps . -w wheels/`` (in a private build directory, so it
  does not disturb the editable build in build/).
"""
from __future__ import annotations

import argparse
import glob
import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ADDON = os.path.join(ROOT, "addon")
DIST = os.path.join(ROOT, "dist")
SKIP = ("__pycache__", ".pyc", "enable_from_repo.py")


def addon_files():
    for dirpath, dirnames, files in os.walk(ADDON):
        dirnames[:] = [d for d in dirnames if d not in ("__pycache__", "vendor")]
        for f in sorted(files):
            if not f.endswith(SKIP[1:]) and f not in SKIP:
                full = os.path.join(dirpath, f)
                yield full, os.path.relpath(full, ADDON)


def core_sources():
    base = os.path.join(ROOT, "raycast_core")
    for dirpath, dirnames, files in os.walk(base):
        dirnames[:] = [d for d in dirnames if d not in ("__pycache__", "cpp")]
        for f in sorted(files):
            if f.endswith(".py"):
                full = os.path.join(dirpath, f)
                yield full, os.path.relpath(full, ROOT)


def version() -> str:
    text = open(os.path.join(ADDON, "blender_manifest.toml")).read()
    return re.search(r'^version\s*=\s*"([^"]+)"', text, re.M).group(1)


def build_legacy(ver: str) -> str:
    out = os.path.join(DIST, f"whitted_raycaster-{ver}-legacy.zip")
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for full, rel in addon_files():
            if rel != "blender_manifest.toml":
                z.write(full, f"whitted_raycaster/{rel}")
        for full, rel in core_sources():
            z.write(full, f"whitted_raycaster/vendor/{rel}")
    return out


def build_wheel(wheel_dir: str) -> str:
    os.makedirs(wheel_dir, exist_ok=True)
    build_dir = os.path.join(tempfile.gettempdir(), "whitted_wheel_build")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-build-isolation", "--no-deps",
                    "-C", f"build-dir={build_dir}", ".", "-w", wheel_dir], cwd=ROOT, check=True)
    wheels = sorted(glob.glob(os.path.join(wheel_dir, "raycast_core-*-cp311-*.whl")),
                    key=os.path.getmtime)
    if not wheels:
        raise SystemExit(f"no cp311 raycast_core wheel in {wheel_dir}")
    return wheels[-1]


def build_extension(ver: str, wheel: str) -> str:
    out = os.path.join(DIST, f"whitted_raycaster-{ver}-linux-x64.zip")
    manifest = open(os.path.join(ADDON, "blender_manifest.toml")).read()
    name = os.path.basename(wheel)
    manifest = re.sub(r"^wheels\s*=\s*\[\]", f'wheels = ["./wheels/{name}"]', manifest,
                      flags=re.M)
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for full, rel in addon_files():
            if rel not in ("blender_manifest.toml", "README.md"):
                z.write(full, rel)
        z.writestr("blender_manifest.toml", manifest)
        z.write(wheel, f"wheels/{name}")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-wheel", action="store_true",
                    help="reuse the newest wheel in wheels/ instead of building one")
    args = ap.parse_args(argv)
    os.makedirs(DIST, exist_ok=True)
    ver = version()
    print("legacy:", build_legacy(ver))
    wheel_dir = os.path.join(ROOT, "wheels")
    if args.skip_wheel:
        found = sorted(glob.glob(os.path.join(wheel_dir, "raycast_core-*-cp311-*.whl")))
        if not found:
            raise SystemExit("--skip-wheel: no wheel in wheels/")
        wheel = found[-1]
    else:
        wheel = build_wheel(wheel_dir)
    print("wheel:", wheel)
    print("extension:", build_extension(ver, wheel))


if __name__ == "__main__":
    main()
