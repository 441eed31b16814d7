"""Settings stored in the .blend: ``scene.whitted`` (render settings) and ``object.whitted``.

Inputs: none. Outputs: the PropertyGroups, read by ``export.render_settings_from_scene`` (which
turns them into a ``raycast_core.RenderSettings``) and drawn by ``ui.py``.

``scene.whitted.preset`` is the quality preset (``raycast_core.presets``: draft / final /
reference, each with its measured cost in the tooltip). It is not stored: reading it names the
preset whose quality settings (``PRESET_FIELDS``) equal the current ones, else CUSTOM; setting it
writes that preset's values. Machine settings (threads, tile size, backend) and Blender's own
(film transparency, filter size) are left alone.
"""
import math

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty)
from raycast_core.presets import PRESETS

# RenderSettings fields a preset sets (the quality ones; the rest stay the user's)
PRESET_FIELDS = ("samples", "pixel_filter", "max_depth", "precision", "triangle_test",
                 "sphere_test", "offset", "fixed_epsilon", "shadows", "reflection", "refraction",
                 "supersampling")
_PRESET_NAMES = tuple(PRESETS)                   # draft, final, reference: enum values 1, 2, 3


def preset_cost(name: str) -> str:
    """The measured cost of a preset, as shown in the panel."""
    p = PRESETS[name]
    return (f"{p.measured_ms:,.1f} ms, RMSE {p.measured_rmse:.2g} "
            "(Whitted scene 160x120, 1 thread)")


_PRESET_ITEMS = [("CUSTOM", "Custom", "The settings differ from every preset", 0)] + [
    (n, n.capitalize(), f"{PRESETS[n].description}. Measured: {preset_cost(n)}", k + 1)
    for k, n in enumerate(_PRESET_NAMES)]


def _matches(props, settings) -> bool:
    for f in PRESET_FIELDS:
        a, b = getattr(props, f), getattr(settings, f)
        if isinstance(b, float):
            if not math.isclose(a, b, rel_tol=1e-6):     # FloatProperty stores float32
                return False
        elif a != b:
            return False
    return True


def current_preset(props) -> str:
    """The preset whose quality settings are the current ones, else 'CUSTOM'."""
    return next((n for n in _PRESET_NAMES if _matches(props, PRESETS[n].settings)), "CUSTOM")


def apply_preset(props, name: str):
    """Writes preset ``name``'s quality settings into ``props`` (a WhittedSceneSettings)."""
    settings = PRESETS[name].settings
    for f in PRESET_FIELDS:
        setattr(props, f, getattr(settings, f))


def _get_preset(self) -> int:
    name = current_preset(self)
    return 0 if name == "CUSTOM" else _PRESET_NAMES.index(name) + 1


def _set_preset(self, value: int):
    if value > 0:
        apply_preset(self, _PRESET_NAMES[value - 1])

_OVERRIDE_ITEMS = [("AUTO", "Auto", "Trace the effect when the scene calls for it"),
                   ("ON", "On", "Always trace the effect"),
                   ("OFF", "Off", "Never trace the effect")]


class WhittedSceneSettings(bpy.types.PropertyGroup):
    preset: EnumProperty(name="Preset", items=_PRESET_ITEMS, get=_get_preset, set=_set_preset,
                         description="Quality preset (measured time and image error on the "
                                     "benchmark scene); Custom when settings were changed")
    samples: IntProperty(name="Samples", description="Samples per pixel (1 = exactly the pixel "
                         "centre; more are stratified)", default=1, min=1, max=4096)
    pixel_filter: EnumProperty(name="Pixel Filter", default="box", items=[
        ("box", "Box", "Average of the pixel's samples"),
        ("blackman_harris", "Blackman-Harris", "Blender's default filter (width = Filter Size)")])
    max_depth: IntProperty(name="Max Depth", description="Maximum number of specular bounces",
                           default=8, min=0, max=64)
    precision: EnumProperty(name="Precision", default="float32", items=[
        ("float32", "Float 32", "Single-precision rays and hits"),
        ("float64", "Float 64", "Double-precision rays and hits")])
    render_space: EnumProperty(name="Rendering Space", default="auto", items=[
        ("auto", "Auto", "Scenes far from the world origin are traced next to the camera, so that "
                         "float32 keeps its precision there (the picture does not change)"),
        ("world", "World", "Always trace in world coordinates")])
    triangle_test: EnumProperty(name="Triangle Test", default="watertight", items=[
        ("watertight", "Watertight", "Woop, Benthin and Wald 2013"),
        ("moller_trumbore", "Moller-Trumbore", "The classic barycentric test")])
    sphere_test: EnumProperty(name="Sphere Test", default="robust", items=[
        ("robust", "Robust", "Ray Tracing Gems ch. 7"),
        ("algebraic", "Algebraic", "Textbook quadratic"),
        ("geometric", "Geometric", "Early-rejection geometric form")])
    offset: EnumProperty(name="Ray Offset", default="error_bounds", items=[
        ("error_bounds", "Error Bounds", "pbrt-v4: offset by the hit point's rounding-error bound"),
        ("ulp", "ULP", "Ray Tracing Gems ch. 6 integer-ulp offset"),
        ("fixed", "Fixed", "Origin + epsilon * normal"),
        ("mitsuba", "Mitsuba", "(1 + max|p|) * 8.94e-5 along the normal")])
    fixed_epsilon: FloatProperty(name="Epsilon", default=1e-4, min=0.0, precision=6,
                                 description="Offset for the Fixed strategy (scene units)")
    shadows: EnumProperty(name="Shadows", items=_OVERRIDE_ITEMS, default="AUTO")
    reflection: EnumProperty(name="Reflection", items=_OVERRIDE_ITEMS, default="AUTO")
    refraction: EnumProperty(name="Refraction", items=_OVERRIDE_ITEMS, default="AUTO")
    supersampling: EnumProperty(name="Supersampling", items=_OVERRIDE_ITEMS, default="AUTO")
    area_samples: IntProperty(name="Area Light Samples", default=4, min=1, max=64,
                              description="Shadow samples per axis for area lights (n x n)")
    threads: IntProperty(name="Threads", description="0 = all cores", default=0, min=0, max=1024)
    tile_size: IntProperty(name="Tile Size", default=64, min=8, max=4096)
    backend: EnumProperty(name="Backend", default="cpp", items=[
        ("cpp", "C++", "The compiled core (falls back to the reference if it cannot load)"),
        ("reference", "NumPy Reference", "The slow bpy-free NumPy oracle")])


class WhittedObjectSettings(bpy.types.PropertyGroup):
    analytic_sphere: BoolProperty(
        name="Render as analytic sphere", default=False,
        description="Replace this mesh by an exact sphere: centre and radius from its bounding "
                    "box and transform")


_classes = (WhittedSceneSettings, WhittedObjectSettings)


def register():
    for c in _classes:
        bpy.utils.register_class(c)
    bpy.types.Scene.whitted = PointerProperty(type=WhittedSceneSettings)
    bpy.types.Object.whitted = PointerProperty(type=WhittedObjectSettings)


def unregister():
    del bpy.types.Object.whitted
    del bpy.types.Scene.whitted
    for c in reversed(_classes):
        bpy.utils.unregister_class(c)
