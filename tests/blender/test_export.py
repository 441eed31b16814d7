"""addon/export against Blender itself (bpy 5.0.1): cameras, materials, lights, visibility,
instancing, smooth normals, and a ~1M-triangle mesh-export benchmark.
"""
import math
import time

import numpy as np
import pytest

pytestmark = pytest.mark.blender


def _add(bpy, name, data):
    ob = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def _cube(bpy, loc=(0, 0, 0), name="Cube"):
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=loc)
    ob = bpy.context.view_layer.objects.active
    ob.name = name
    return ob


def _export(bpy):
    from addon.export import export_scene
    return export_scene(bpy.context.evaluated_depsgraph_get())


def _project(cam_ob, dg, W, H, pax, pay, points):
    """Blender's own projection: calc_matrix_camera @ view -> pixel coords (x right, y down)."""
    P = np.array(cam_ob.calc_matrix_camera(dg, x=W, y=H, scale_x=pax, scale_y=pay))
    V = np.array(cam_ob.matrix_world.inverted())
    ph = np.c_[points, np.ones(len(points))] @ (P @ V).T
    ndc = ph[:, :2] / ph[:, 3:4]
    return (ndc[:, 0] + 1) / 2 * W, (1 - ndc[:, 1]) / 2 * H


@pytest.mark.parametrize("seed", range(6))
def test_camera_rays_match_calc_matrix_camera(seed, empty_scene, bpy_module):
    """Random type, fit, shift, lens, resolution, pixel aspect: each exported ray, followed to
    any depth, projects back onto its own pixel with Blender's matrix. Tolerance 5e-6 of the
    image size: Blender's matrices are float32 (6e-8 relative) and the points lie up to ~25 units
    from the origin, so the projection itself carries ~1e-6; a wrong fit or shift is >1e-2."""
    from addon.export.camera import camera_from_object
    bpy = bpy_module
    rng = np.random.default_rng(seed)
    sc = empty_scene
    r = sc.render
    r.resolution_x, r.resolution_y = (int(v) for v in rng.integers(16, 400, 2))
    r.resolution_percentage = int(rng.choice([25, 50, 100]))
    r.pixel_aspect_x, r.pixel_aspect_y = (float(v) for v in rng.uniform(0.5, 2.0, 2))
    cam = bpy.data.cameras.new("Cam")
    cam.type = "ORTHO" if seed % 3 == 2 else "PERSP"
    cam.sensor_fit = ("AUTO", "HORIZONTAL", "VERTICAL")[seed % 3]
    cam.lens = float(rng.uniform(15, 100))
    cam.sensor_width, cam.sensor_height = (float(v) for v in rng.uniform(10, 40, 2))
    cam.ortho_scale = float(rng.uniform(1, 10))
    cam.shift_x, cam.shift_y = (float(v) for v in rng.uniform(-0.6, 0.6, 2))
    ob = _add(bpy, "Cam", cam)
    ob.location = tuple(rng.uniform(-5, 5, 3))
    ob.rotation_euler = tuple(rng.uniform(-math.pi, math.pi, 3))
    sc.camera = ob
    dg = bpy.context.evaluated_depsgraph_get()
    camera, _ = camera_from_object(ob.evaluated_get(dg), r)
    W, H = camera.width, camera.height
    assert (W, H) == (r.resolution_x * r.resolution_percentage // 100,
                      r.resolution_y * r.resolution_percentage // 100)
    px = rng.uniform(0, W, 200)
    py = rng.uniform(0, H, 200)
    rays = camera.generate_rays(px, py)
    t = rng.uniform(1.0, 20.0, 200)[:, None]
    pts = rays.origins + t * rays.directions
    bx, by = _project(ob, dg, W, H, r.pixel_aspect_x, r.pixel_aspect_y, pts)
    np.testing.assert_allclose(bx / W, px / W, atol=5e-6)
    np.testing.assert_allclose(by / H, py / H, atol=5e-6)


def test_materials_from_node_trees(empty_scene, bpy_module):
    bpy = bpy_module
    from raycast_core.scene import MAT_CONDUCTOR, MAT_DIELECTRIC, MAT_DIFFUSE

    def mat(name, idname, **inputs):
        m = bpy.data.materials.new(name)
        nt = m.node_tree if m.node_tree else (setattr(m, "use_nodes", True) or m.node_tree)
        nt.nodes.clear()
        out = nt.nodes.new("ShaderNodeOutputMaterial")
        n = nt.nodes.new(idname)
        for k, v in inputs.items():
            n.inputs[k].default_value = v
        nt.links.new(n.outputs[0], out.inputs["Surface"])
        return m, n
    specs = [mat("P_metal", "ShaderNodeBsdfPrincipled", **{"Base Color": (0.9, 0.5, 0.2, 1),
                                                            "Metallic": 1.0, "Roughness": 0.0}),
             mat("P_glass", "ShaderNodeBsdfPrincipled", **{"Transmission Weight": 1.0,
                                                            "IOR": 1.33, "Roughness": 0.0}),
             mat("P_emit", "ShaderNodeBsdfPrincipled", **{"Base Color": (0.2, 0.3, 0.4, 1),
                                                           "Emission Color": (1, 0.5, 0.25, 1),
                                                           "Emission Strength": 4.0}),
             mat("Glossy", "ShaderNodeBsdfAnisotropic", Color=(0.7, 0.7, 0.6, 1), Roughness=0.0),
             mat("Glass", "ShaderNodeBsdfGlass", Color=(1, 1, 1, 1), IOR=1.5, Roughness=0.0),
             mat("Emit", "ShaderNodeEmission", Color=(1, 1, 1, 1), Strength=2.5),
             mat("Diffuse", "ShaderNodeBsdfDiffuse", Color=(0.1, 0.2, 0.3, 1))]
    # a checker texture on a Diffuse colour: first colour, warned
    m, n = mat("Checkered", "ShaderNodeBsdfDiffuse")
    chk = m.node_tree.nodes.new("ShaderNodeTexChecker")
    chk.inputs["Color1"].default_value = (0.9, 0.1, 0.1, 1)
    m.node_tree.links.new(chk.outputs["Color"], n.inputs["Color"])
    specs.append((m, n))
    for k, (m, _) in enumerate(specs):
        ob = _cube(bpy, (3 * k, 0, 0), f"Obj_{m.name}")
        ob.data.materials.append(m)
    ex = _export(bpy)
    t = ex.scene.materials
    idx = {name: i for i, name in enumerate(t.names)}
    assert t.kind[idx["P_metal"]] == MAT_CONDUCTOR
    np.testing.assert_allclose(t.color[idx["P_metal"]], (0.9, 0.5, 0.2), rtol=1e-6)
    assert t.kind[idx["P_glass"]] == MAT_DIELECTRIC and abs(t.ior[idx["P_glass"]] - 1.33) < 1e-6
    assert t.kind[idx["P_emit"]] == MAT_DIFFUSE
    np.testing.assert_allclose(t.emission[idx["P_emit"]], (4, 2, 1), rtol=1e-6)
    assert t.kind[idx["Glossy"]] == MAT_CONDUCTOR
    assert t.kind[idx["Glass"]] == MAT_DIELECTRIC and abs(t.ior[idx["Glass"]] - 1.5) < 1e-6
    np.testing.assert_allclose(t.emission[idx["Emit"]], (2.5, 2.5, 2.5), rtol=1e-6)
    np.testing.assert_allclose(t.color[idx["Emit"]], 0)
    np.testing.assert_allclose(t.color[idx["Diffuse"]], (0.1, 0.2, 0.3), rtol=1e-6)
    np.testing.assert_allclose(t.color[idx["Checkered"]], (0.9, 0.1, 0.1), rtol=1e-6)
    assert any("Checker" in w and "Checkered" in w for w in ex.warnings), ex.warnings


def test_unsupported_tree_reported_by_name(empty_scene, bpy_module):
    bpy = bpy_module
    m = bpy.data.materials.new("MixMat")
    nt = m.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    mix = nt.nodes.new("ShaderNodeMixShader")
    mix.name = "TheMix"
    mix.inputs["Fac"].default_value = 0.8
    d = nt.nodes.new("ShaderNodeBsdfDiffuse")
    g = nt.nodes.new("ShaderNodeBsdfAnisotropic")
    nt.links.new(d.outputs[0], mix.inputs[1])
    nt.links.new(g.outputs[0], mix.inputs[2])
    nt.links.new(mix.outputs[0], out.inputs["Surface"])
    _cube(bpy).data.materials.append(m)
    ex = _export(bpy)
    assert any("MixMat" in w and "TheMix" in w for w in ex.warnings), ex.warnings
    from raycast_core.scene import MAT_CONDUCTOR
    assert ex.scene.materials.kind[ex.scene.materials.names.index("MixMat")] == MAT_CONDUCTOR


def test_lights_convert_with_units(empty_scene, bpy_module):
    """Blender power -> radiometric values through raycast_core.units (formulas in lights.py)."""
    bpy = bpy_module
    _cube(bpy)
    pt = bpy.data.lights.new("P", "POINT")
    pt.energy, pt.color, pt.shadow_soft_size = 100.0, (1.0, 0.5, 0.25), 0.0
    pt.exposure = 1.0
    pt.use_shadow = False
    sp = bpy.data.lights.new("S", "SPOT")
    sp.energy, sp.spot_size, sp.spot_blend = 50.0, math.radians(60), 0.25
    sun = bpy.data.lights.new("Sun", "SUN")
    sun.energy = 3.0
    ar = bpy.data.lights.new("A", "AREA")
    ar.energy, ar.shape, ar.size, ar.size_y = 20.0, "RECTANGLE", 2.0, 0.5
    dk = bpy.data.lights.new("D", "AREA")
    dk.energy, dk.shape, dk.size = 20.0, "DISK", 1.0
    obs = {}
    for k, data in enumerate([pt, sp, sun, ar, dk]):
        obs[data.name] = _add(bpy, data.name, data)
        obs[data.name].location = (k, 1, 3)
    obs["A"].scale = (2, 1, 1)
    obs["S"].rotation_euler = (math.pi / 2, 0, 0)            # -Z rotated to +Y
    ex = _export(bpy)
    L = ex.scene.lights
    i = {n: k for k, n in enumerate(L.names)}
    np.testing.assert_allclose(L.radiance[i["P"]], 100 * 2 * np.array([1, .5, .25]) / (4 * np.pi))
    assert not L.cast_shadow[i["P"]] and L.cast_shadow[i["S"]]
    assert abs(L.spot_cos_half[i["S"]] - math.cos(math.radians(30))) < 1e-6
    assert abs(L.spot_blend[i["S"]] - 0.25) < 1e-6
    np.testing.assert_allclose(L.direction[i["S"]], (0, 1, 0), atol=1e-6)
    np.testing.assert_allclose(L.radiance[i["Sun"]], 3.0)
    np.testing.assert_allclose(L.direction[i["Sun"]], (0, 0, -1), atol=1e-7)
    # area: L = Phi / (pi A), A = 2 * 0.5 * scale 2 = 2 m^2; half-axes carry the scale
    np.testing.assert_allclose(L.radiance[i["A"]], 20 / (math.pi * 2.0))
    np.testing.assert_allclose(L.u[i["A"]], (2.0, 0, 0), atol=1e-6)
    np.testing.assert_allclose(L.v[i["A"]], (0, 0.25, 0), atol=1e-6)
    np.testing.assert_allclose(L.radiance[i["D"]], 20 / (math.pi * math.pi / 4))


def test_visibility_pass_index_hidden_and_analytic_spheres(empty_scene, bpy_module):
    import raycast_core as rc
    bpy = bpy_module
    a = _cube(bpy, (0, 0, 0), "A")
    a.visible_camera = False
    a.visible_glossy = False
    a.pass_index = 7
    b = _cube(bpy, (3, 0, 0), "B")
    b.hide_render = True
    bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, location=(0, 5, 1))
    s = bpy.context.view_layer.objects.active
    s.name = "Ball"
    s.scale = (0.5, 0.5, 0.5)
    s["Render as analytic sphere"] = True                  # custom-property path
    bpy.ops.mesh.primitive_uv_sphere_add(radius=2.0, location=(5, 5, 2))
    s2 = bpy.context.view_layer.objects.active
    s2.name = "Ball2"
    s2.whitted.analytic_sphere = True                      # RNA-property path
    ex = _export(bpy)
    sc = ex.scene
    names = list(sc.object_names)
    assert "B" not in names
    va = sc.object_visibility[names.index("A")]
    assert va == rc.VIS_SHADOW | rc.VIS_TRANSMISSION
    assert sc.object_pass_index[names.index("A")] == 7
    assert sc.num_spheres == 2
    k = int(np.argmax(sc.sphere_radius))
    np.testing.assert_allclose(sc.sphere_center[k], (5, 5, 2), atol=1e-6)
    np.testing.assert_allclose(sc.sphere_radius, sorted([0.5, 2.0], key=lambda r: r != 0.5)
                               if k == 1 else [2.0, 0.5], rtol=1e-6)


def test_smooth_normals_and_transform(empty_scene, bpy_module):
    """Smooth shading gives per-corner normals (bpy corner_normals), transformed by M^-T;
    flat shading gives the geometric normal at every corner."""
    bpy = bpy_module
    bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, location=(1, 2, 3))
    ob = bpy.context.view_layer.objects.active
    bpy.ops.object.shade_smooth()
    ob.scale = (2, 1, 1)
    ex = _export(bpy)
    sc = ex.scene
    p = sc.positions[sc.triangles]                         # (T,3,3)
    # ellipsoid x^2/4 + y^2 + z^2 = 1 around (1,2,3): normal ~ grad = (x/4, y, z)
    q = p - np.array([1, 2, 3])
    grad = q * np.array([0.25, 1, 1])
    grad /= np.linalg.norm(grad, axis=2, keepdims=True)
    cos = np.sum(grad * sc.corner_normals, axis=2)
    assert cos.min() > 0.999, cos.min()                    # UV-sphere vertex normals are exact
    bpy.ops.object.shade_flat()
    sc = _export(bpy).scene
    ng = np.cross(sc.positions[sc.triangles[:, 1]] - sc.positions[sc.triangles[:, 0]],
                  sc.positions[sc.triangles[:, 2]] - sc.positions[sc.triangles[:, 0]])
    ng /= np.linalg.norm(ng, axis=1, keepdims=True)
    assert np.allclose(sc.corner_normals, ng[:, None, :], atol=1e-6)


def test_instances_read_each_mesh_once(open_blend, bpy_module):
    from addon.export import export_scene
    open_blend("instancing", 10)
    ex = export_scene(bpy_module.context.evaluated_depsgraph_get())
    st = ex.stats
    assert st["instances"] == 18                           # 9 collection instances x 2 objects
    assert st["spheres"] == 9                              # PropBall is an analytic sphere
    assert st["mesh_reads"] == 3 and st["mesh_cache_hits"] == 8   # cube, array posts, floor
    # the array modifier made 6 posts out of one cylinder
    names = list(ex.scene.object_names)
    posts = ex.scene.tri_object == names.index("ArrayPosts")
    assert posts.sum() == 6 * (32 * 2 + 2 * 30)   # 6 x (32 side quads + two 32-gon caps)


def test_mesh_export_benchmark_1m_triangles(empty_scene, bpy_module, capsys):
    """~1M triangles: times the bpy read (foreach_get) and the SceneBuilder; prints, no assertion
    on time."""
    bpy = bpy_module
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=708, y_subdivisions=708, size=10)
    ob = bpy.context.view_layer.objects.active
    bpy.ops.object.shade_smooth()
    t0 = time.perf_counter()
    ex = _export(bpy)
    total = time.perf_counter() - t0
    n = ex.scene.num_triangles
    assert n == 2 * 708 * 708
    with capsys.disabled():
        print(f"\n[bench] mesh export: {n:,} smooth triangles in {total:.2f} s "
              f"(bpy read {ex.stats['mesh_read_s']:.2f} s, builder {ex.stats['build_s']:.2f} s, "
              f"{n / total / 1e6:.2f} M tris/s)")
