"""Panels: our settings (Render and Object properties) and our id in the built-in panels.

Inputs: ``scene.whitted``, ``object.whitted``, ``view_layer`` pass flags. Outputs: UI only.
The render panel starts with the quality preset and, for a preset, its measured cost.
Built-in panels get ``WHITTED_RAYCASTER`` added to their ``COMPAT_ENGINES`` (output, dimensions,
camera, light, material, world); names missing in a Blender version are skipped.
"""
import bpy

from .properties import current_preset, preset_cost

ENGINE = "WHITTED_RAYCASTER"

BUILTIN_PANELS = (
    # output, dimensions, frame range, colour management
    "RENDER_PT_format", "RENDER_PT_frame_range", "RENDER_PT_time_stretching", "RENDER_PT_output",
    "RENDER_PT_encoding", "RENDER_PT_stamp", "RENDER_PT_color_management",
    "RENDER_PT_post_processing",
    # camera
    "DATA_PT_context_camera", "DATA_PT_lens", "DATA_PT_camera", "DATA_PT_camera_display",
    "DATA_PT_camera_safe_areas",
    # light
    "DATA_PT_context_light", "DATA_PT_EEVEE_light", "DATA_PT_spot", "DATA_PT_area",
    "DATA_PT_EEVEE_light_shadow",
    # previews (bl_use_preview): material and light
    "MATERIAL_PT_preview", "DATA_PT_preview",
    # material
    "EEVEE_MATERIAL_PT_context_material", "EEVEE_MATERIAL_PT_surface", "MATERIAL_PT_custom_props",
    # world
    "WORLD_PT_context_world", "EEVEE_WORLD_PT_surface", "WORLD_PT_custom_props",
    # view layer, object
    "VIEWLAYER_PT_layer", "OBJECT_PT_visibility",
)


class _WhittedPanel:
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    COMPAT_ENGINES = {ENGINE}

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES


class RENDER_PT_whitted_sampling(_WhittedPanel, bpy.types.Panel):
    bl_label = "Whitted Raycaster"
    bl_context = "render"

    def draw(self, context):
        p = context.scene.whitted
        lay = self.layout
        lay.use_property_split = True
        col = lay.column()
        col.prop(p, "preset")
        name = current_preset(p)
        if name != "CUSTOM":
            col.label(text=f"Measured: {preset_cost(name)}")
        col = lay.column()
        col.prop(p, "samples")
        col.prop(p, "pixel_filter")
        col.prop(p, "max_depth")
        col.prop(p, "area_samples")
        col = lay.column(heading="Effects")
        col.prop(p, "shadows")
        col.prop(p, "reflection")
        col.prop(p, "refraction")
        col.prop(p, "supersampling")
        col = lay.column()
        col.prop(context.scene.render, "film_transparent")


class RENDER_PT_whitted_accuracy(_WhittedPanel, bpy.types.Panel):
    bl_label = "Accuracy"
    bl_context = "render"
    bl_parent_id = "RENDER_PT_whitted_sampling"

    def draw(self, context):
        p = context.scene.whitted
        lay = self.layout
        lay.use_property_split = True
        lay.prop(p, "precision")
        lay.prop(p, "render_space")
        lay.prop(p, "triangle_test")
        lay.prop(p, "sphere_test")
        lay.prop(p, "offset")
        row = lay.row()
        row.enabled = p.offset == "fixed"
        row.prop(p, "fixed_epsilon")


class RENDER_PT_whitted_performance(_WhittedPanel, bpy.types.Panel):
    bl_label = "Performance"
    bl_context = "render"
    bl_parent_id = "RENDER_PT_whitted_sampling"

    def draw(self, context):
        p = context.scene.whitted
        lay = self.layout
        lay.use_property_split = True
        lay.prop(p, "backend")
        lay.prop(p, "threads")
        lay.prop(p, "tile_size")


class VIEWLAYER_PT_whitted_passes(_WhittedPanel, bpy.types.Panel):
    bl_label = "Passes"
    bl_context = "view_layer"

    def draw(self, context):
        vl = context.view_layer
        lay = self.layout
        lay.use_property_split = True
        col = lay.column(heading="Data")
        col.prop(vl, "use_pass_z")
        col.prop(vl, "use_pass_normal")
        col.prop(vl, "use_pass_object_index")


class OBJECT_PT_whitted(_WhittedPanel, bpy.types.Panel):
    bl_label = "Whitted Raycaster"
    bl_context = "object"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and context.object is not None and \
            context.object.type == "MESH"

    def draw(self, context):
        ob = context.object
        lay = self.layout
        lay.prop(ob.whitted, "analytic_sphere")
        col = lay.column(heading="Ray Visibility")
        for attr in ("visible_camera", "visible_shadow", "visible_glossy", "visible_transmission"):
            if hasattr(ob, attr):
                col.prop(ob, attr)
        lay.prop(ob, "pass_index")


_classes = (RENDER_PT_whitted_sampling, RENDER_PT_whitted_accuracy, RENDER_PT_whitted_performance,
            VIEWLAYER_PT_whitted_passes, OBJECT_PT_whitted)
_patched: list = []


def register():
    for c in _classes:
        bpy.utils.register_class(c)
    for name in BUILTIN_PANELS:
        panel = getattr(bpy.types, name, None)
        engines = getattr(panel, "COMPAT_ENGINES", None)
        if engines is not None and ENGINE not in engines:
            engines.add(ENGINE)
            _patched.append(panel)


def unregister():
    for panel in _patched:
        panel.COMPAT_ENGINES.discard(ENGINE)
    _patched.clear()
    for c in reversed(_classes):
        bpy.utils.unregister_class(c)
