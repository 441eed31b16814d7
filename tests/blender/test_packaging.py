"""The packages from scripts/build_addon.py, installed the way users install them.

* legacy zip -> Debian's Blender 3.4.1 (Preferences add-on install into a private
  BLENDER_USER_SCRIPTS), rendering a still with the vendored NumPy reference;
* extension zip (slow: builds the cp311 wheel) -> bpy 5.0.1 ``extensions.package_install_files``
  into a private BLENDER_USER_RESOURCES, rendering with the bundled wheel's C++ core (the
  repository checkout and its editable install are taken off sys.path first).
"""
import json
import os
import shutil
import subprocess
import sys

import pytest

from blender_helpers import BLEND_DIR, ROOT

pytestmark = pytest.mark.blender
VENV_SITE = os.path.join(ROOT, ".venv", "lib", "python3.11", "site-packages")


def _build(*args):
    p = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "build_addon.py"), *args],
                       capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert p.returncode == 0, p.stdout + p.stderr
    return {k: v.strip() for k, v in (line.split(":", 1) for line in p.stdout.splitlines()
                                      if ":" in line)}


def _markers(stdout):
    return [json.loads(line.split("WHITTED_RAYCASTER:", 1)[1]) for line in stdout.splitlines()
            if line.startswith("WHITTED_RAYCASTER: {")]


@pytest.mark.skipif(shutil.which("blender") is None, reason="no blender binary")
def test_legacy_zip_in_blender_34(tmp_path):
    import zipfile
    ver = open(os.path.join(ROOT, "addon", "blender_manifest.toml")).read().split(
        'version = "')[1].split('"')[0]
    legacy = os.path.join(ROOT, "dist", f"whitted_raycaster-{ver}-legacy.zip")
    if not os.path.exists(legacy) or os.path.getmtime(legacy) < os.path.getmtime(
            os.path.join(ROOT, "addon", "engine.py")):
        from importlib import util
        spec = util.spec_from_file_location("build_addon", os.path.join(ROOT, "scripts",
                                                                        "build_addon.py"))
        mod = util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        os.makedirs(mod.DIST, exist_ok=True)
        legacy = mod.build_legacy(ver)
    names = zipfile.ZipFile(legacy).namelist()
    assert "whitted_raycaster/__init__.py" in names
    assert "whitted_raycaster/vendor/raycast_core/reference/tracer.py" in names
    assert not any(n.endswith(".so") for n in names)
    shutil.copy(os.path.join(BLEND_DIR, "whitted.blend"), tmp_path / "w.blend")
    # Debian's blender has no numpy of its own here: borrow the venv's (same CPython 3.11 ABI)
    expr = (f"import sys, bpy; sys.path.append({VENV_SITE!r}); "
            f"bpy.ops.preferences.addon_install(filepath={legacy!r}); "
            "bpy.ops.preferences.addon_enable(module='whitted_raycaster'); "
            "bpy.context.scene.render.resolution_percentage = 10")
    env = dict(os.environ, BLENDER_USER_SCRIPTS=str(tmp_path / "scripts"))
    p = subprocess.run(["blender", "-b", str(tmp_path / "w.blend"), "--python-expr", expr,
                        "-E", "WHITTED_RAYCASTER", "-o", "//leg_", "-f", "1"],
                       capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert (tmp_path / "scripts" / "addons" / "whitted_raycaster" / "vendor").is_dir()
    m = _markers(p.stdout)
    assert len(m) == 1 and m[0]["backend"] == "reference", p.stdout
    assert "raycast_core: vendored" in p.stdout
    assert (tmp_path / "leg_0001.png").exists()


@pytest.mark.slow
def test_extension_zip_with_wheel_in_bpy_50(tmp_path):
    out = _build()
    ext = out["extension"]
    script = tmp_path / "ext.py"
    script.write_text(f"""
import sys
sys.meta_path = [f for f in sys.meta_path if "editable" not in type(f).__module__.lower()]
sys.path = [p for p in sys.path if p and p.rstrip("/") != {ROOT!r}]
import bpy
assert bpy.ops.extensions.package_install_files(filepath={ext!r}, repo="user_default",
                                                enable_on_install=True) == {{"FINISHED"}}
import raycast_core
print("CORE", raycast_core.__file__)
bpy.ops.wm.open_mainfile(filepath={os.path.join(BLEND_DIR, "whitted.blend")!r})
bpy.context.scene.render.resolution_percentage = 25
bpy.ops.render.render()
""")
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "res"))
    p = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       timeout=300, env=env, cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    core = next(line for line in p.stdout.splitlines() if line.startswith("CORE"))
    assert str(tmp_path / "res") in core                     # the wheel, not the checkout
    m = _markers(p.stdout)
    assert len(m) == 1 and m[0]["backend"] == "cpp", p.stdout
    assert m[0]["rays"]["camera"] == 80 * 60
