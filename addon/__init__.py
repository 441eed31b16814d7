"""Whitted Raycaster: a Blender render engine backed by ``raycast_core``.

Inputs: none at import time (bpy is imported by the submodules). ``register()`` adds, in order, the
property groups (``scene.whitted``, ``object.whitted``), the RenderEngine ``WHITTED_RAYCASTER`` and the
panels; ``unregister()`` removes them in reverse order.

Where raycast_core comes from (``_ensure_core_on_path``): an installed package (the extension's
bundled wheel), else ``vendor/`` next to this file (the legacy zip), else the repository root when
the add-on is imported from a checkout (tests, ``blender -b --python addon/enable_from_repo.py``).
"""
import importlib.util
import os
import sys

bl_info = {
    "name": "Whitted Raycaster",
    "author": "Whitted Raycaster developers",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "Properties > Render > Render Engine > Whitted Raycaster",
    "description": "Whitted-style ray caster (C++ core with a NumPy reference fallback)",
    "category": "Render",
}

_HERE = os.path.dirname(os.path.abspath(__file__))


def _ensure_core_on_path():
    """Makes ``import raycast_core`` work; returns where it was found (for the render report)."""
    if importlib.util.find_spec("raycast_core") is not None:
        return "importable"
    for where, path in (("vendored", os.path.join(_HERE, "vendor")),
                        ("repository", os.path.dirname(_HERE))):
        if os.path.isdir(os.path.join(path, "raycast_core")):
            sys.path.insert(0, path)
            return where
    return "missing"


CORE_SOURCE = _ensure_core_on_path()

_modules = []


def register():
    from . import properties, engine, ui
    _modules[:] = [properties, engine, ui]
    for m in _modules:
        m.register()


def unregister():
    for m in reversed(_modules):
        m.unregister()
    _modules.clear()
