"""export.instances.read_instances (the per-instance reader that export_scene and the viewport's
incremental sync share), the ``max_area_samples`` export parameter (previews), and the wall:
the viewport and preview modules read no Blender data themselves."""
import os
import re

import numpy as np
import pytest

from blender_helpers import ROOT

pytestmark = pytest.mark.blender


def _records(bpy):
    from addon.export import read_instances
    out = []
    for rec in read_instances(bpy.context.evaluated_depsgraph_get()):
        # the on-demand readers are valid while the record is current
        data = rec.read_light() if rec.kind == "light" else \
            rec.read_sphere() if rec.kind == "sphere" else rec.read_mesh()
        out.append((rec, data))
    return out


def test_records_of_the_whitted_scene(open_blend, bpy_module):
    bpy = bpy_module
    open_blend("whitted", 20)
    recs = {r.name: (r, d) for r, d in _records(bpy)}
    floor, arrays = recs["CheckerFloor"]
    assert floor.kind == "mesh" and floor.ob_name == "CheckerFloor" and floor.key[1] == "CheckerFloor"
    assert floor.mesh_key is not None and len(arrays.triangles) > 0
    np.testing.assert_array_equal(floor.matrix, np.array(bpy.data.objects["CheckerFloor"].matrix_world))
    assert floor.slots == tuple(s.material.name_full if s.material else None
                                for s in bpy.data.objects["CheckerFloor"].material_slots)
    light, (lt, _) = recs["PointLight"]
    assert light.kind == "light" and lt.kind == "point" and light.data_name is not None
    kinds = {r.kind for r, _ in recs.values()}
    assert kinds <= {"mesh", "sphere", "light"}
    from addon.export import export_scene
    ex = export_scene(bpy.context.evaluated_depsgraph_get(), bpy.context.scene)
    assert ex.stats["objects"] == sum(r.kind != "light" for r, _ in recs.values())
    assert ex.stats["lights"] == sum(r.kind == "light" for r, _ in recs.values())
    assert ex.stats["spheres"] == sum(r.kind == "sphere" for r, _ in recs.values())


def test_instance_keys_are_unique_and_stable(open_blend, bpy_module):
    bpy = bpy_module
    open_blend("instancing", 20)
    first = [r for r, _ in _records(bpy)]
    keys = [r.key for r in first]
    assert len(set(keys)) == len(keys)
    assert any(r.is_instance and "/" in r.name for r in first)
    bpy.context.view_layer.update()
    assert [r.key for r, _ in _records(bpy)] == keys       # same keys on a new evaluation


def test_max_area_samples_caps_area_lights_only(empty_scene, bpy_module):
    bpy = bpy_module
    sc = empty_scene
    bpy.ops.mesh.primitive_cube_add(size=1.0)
    for name, kind in (("A", "AREA"), ("P", "POINT")):
        sc.collection.objects.link(bpy.data.objects.new(name, bpy.data.lights.new(name, kind)))
    sc.whitted.area_samples = 5
    from addon.export import export_scene

    def samples(**kw):
        L = export_scene(bpy.context.evaluated_depsgraph_get(), sc, **kw).scene.lights
        return int(L.samples[L.names.index("A")])
    assert samples() == 5
    assert samples(max_area_samples=2) == 2
    assert samples(max_area_samples=8) == 5                   # a cap, never raises the count


FORBIDDEN = ("to_mesh(", "material_slots", "matrix_world", "object_instances", "bound_box",
             "visible_camera", "foreach_get", "node_tree", "lights.samples")


@pytest.mark.parametrize("module", ["viewport.py", "progressive.py", "preview.py"])
def test_viewport_and_preview_read_no_blender_data(module):
    """The wall: addon/export is the only reader of Blender data (these modules call it)."""
    src = open(os.path.join(ROOT, "addon", module)).read()
    code = re.sub(r'"""[\s\S]*?"""', "", src)                  # docstrings may name them
    assert [w for w in FORBIDDEN if w in code] == []
