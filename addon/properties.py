"""Settings stored in the .blend: ``scene.whitted`` (render settings) and ``object.whitted``.

Inputs: none. Outputs: the PropertyGroups, read by ``export.render_settings_from_scene`` (which
turns them into a ``raycast_core.RenderSettings``) and drawn by ``ui.py``.
"""
import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty)

_OVERRIDE_ITEMS = [("AUTO", "Auto", "Trace the effect when the scene calls for it"),
                   ("ON", "On", "Always trace the effect"),
                   ("OFF", "Off", "Never trace the effect")]


class WhittedSceneSettings(bpy.types.PropertyGroup):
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
