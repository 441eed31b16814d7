"""Builds every scene in blend_files/ with Debian's Blender 3.4.1, so 3.4 and 5.0 both open them.

Run from the repository root:
    blender -b --factory-startup --python blend_files/make_scenes.py [-- name ...]

Inputs: none (everything is built here). Outputs: blend_files/<name>.blend, each with the render
engine WHITTED_RAYCASTER, 320x240 (portrait: 240x320) at 100 %, the Depth/Normal/IndexOB passes
enabled, Standard view transform, hard lights (shadow_soft_size 0, sun angle 0) and Diffuse,
Glossy or Glass BSDFs (not Principled) so that a Cycles comparison is exact.
"""
import math
import os
import sys

import bpy
from mathutils import Vector

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
exec(compile(open(os.path.join(os.path.dirname(HERE), "addon", "enable_from_repo.py")).read(),
             "enable_from_repo.py", "exec"))


# -- helpers ----------------------------------------------------------------------------------
def new_scene(width=320, height=240, world=(0.0, 0.0, 0.0)):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    sc.render.engine = "WHITTED_RAYCASTER"
    sc.render.resolution_x, sc.render.resolution_y = width, height
    sc.render.resolution_percentage = 100
    sc.render.image_settings.file_format = "PNG"
    sc.view_settings.view_transform = "Standard"
    sc.view_settings.look = "None"
    sc.render.dither_intensity = 0.0       # PNGs are exact sRGB encodings of our linear values
    sc.frame_start = sc.frame_end = 1
    vl = sc.view_layers[0]
    vl.use_pass_z = vl.use_pass_normal = vl.use_pass_object_index = True
    w = bpy.data.worlds.new("World")
    w.use_nodes = True
    bg = w.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (*world, 1.0)
    bg.inputs["Strength"].default_value = 1.0
    sc.world = w
    return sc


def material(name, kind="diffuse", color=(0.8, 0.8, 0.8), ior=1.5, strength=1.0):
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    nt = m.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    node = nt.nodes.new({"diffuse": "ShaderNodeBsdfDiffuse", "glossy": "ShaderNodeBsdfGlossy",
                         "glass": "ShaderNodeBsdfGlass", "emission": "ShaderNodeEmission"}[kind])
    node.inputs["Color"].default_value = (*color, 1.0)
    if "Roughness" in node.inputs:
        node.inputs["Roughness"].default_value = 0.0
    if kind == "glass":
        node.inputs["IOR"].default_value = ior
    if kind == "emission":
        node.inputs["Strength"].default_value = strength
    nt.links.new(node.outputs[0], out.inputs["Surface"])
    m.diffuse_color = (*color, 1.0)
    return m


def link(ob, *mats, pass_index=0):
    for m in mats:
        ob.data.materials.append(m)
    ob.pass_index = pass_index
    return ob


def look_at(ob, target):
    d = Vector(target) - ob.location
    ob.rotation_euler = d.to_track_quat("-Z", "Y").to_euler()


def camera(loc, target, lens=35.0, **kw):
    cam = bpy.data.cameras.new("Camera")
    cam.lens = lens
    for k, v in kw.items():
        setattr(cam, k, v)
    ob = bpy.data.objects.new("Camera", cam)
    bpy.context.scene.collection.objects.link(ob)
    ob.location = loc
    look_at(ob, target)
    bpy.context.scene.camera = ob
    return ob


def light(kind, loc, energy, name=None, target=None, color=(1, 1, 1), **kw):
    data = bpy.data.lights.new(name or kind.title(), kind)
    data.energy = energy
    data.color = color
    if kind in ("POINT", "SPOT", "AREA"):
        data.shadow_soft_size = 0.0
    if kind == "SUN":
        data.angle = 0.0
    for k, v in kw.items():
        setattr(data, k, v)
    ob = bpy.data.objects.new(data.name, data)
    bpy.context.scene.collection.objects.link(ob)
    ob.location = loc
    if target is not None:
        look_at(ob, target)
    return ob


def active():
    return bpy.context.view_layer.objects.active


def sphere(loc, radius, mat, analytic=True, name="Sphere", pass_index=0, smooth=True):
    bpy.ops.mesh.primitive_uv_sphere_add(segments=32, ring_count=16, radius=radius, location=loc)
    ob = active()
    ob.name = name
    if smooth:
        bpy.ops.object.shade_smooth()
    ob.whitted.analytic_sphere = analytic
    return link(ob, mat, pass_index=pass_index)


def cube(loc, size, mat, rot=(0, 0, 0), scale=(1, 1, 1), name="Cube", pass_index=0):
    bpy.ops.mesh.primitive_cube_add(size=size, location=loc, rotation=rot)
    ob = active()
    ob.name = name
    ob.scale = scale
    return link(ob, mat, pass_index=pass_index)


def plane(loc, size, mat, rot=(0, 0, 0), name="Plane", pass_index=0):
    bpy.ops.mesh.primitive_plane_add(size=size, location=loc, rotation=rot)
    ob = active()
    ob.name = name
    return link(ob, mat, pass_index=pass_index)


def tiles(name, nx, ny, size, mat_a, mat_b, origin=(0, 0, 0), rot=(0, 0, 0), pass_index=1):
    """A checkerboard of nx*ny square tiles, alternating material slots 0 and 1."""
    ox, oy = -nx * size / 2, -ny * size / 2
    verts = [(ox + i * size, oy + j * size, 0.0) for j in range(ny + 1) for i in range(nx + 1)]
    faces = [(j * (nx + 1) + i, j * (nx + 1) + i + 1, (j + 1) * (nx + 1) + i + 1,
              (j + 1) * (nx + 1) + i) for j in range(ny) for i in range(nx)]
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    for k, p in enumerate(me.polygons):
        p.material_index = ((k % nx) + (k // nx)) % 2
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    ob.location, ob.rotation_euler = origin, rot
    return link(ob, mat_a, mat_b, pass_index=pass_index)


def save(name):
    path = os.path.join(HERE, name + ".blend")
    bpy.ops.wm.save_as_mainfile(filepath=path, compress=True)
    print(f"saved {path}")


# -- scenes -----------------------------------------------------------------------------------
def whitted(offset=(0.0, 0.0, 0.0), name="whitted"):
    """Whitted 1980: checker floor (tiles, two materials), mirror and glass spheres, point light."""
    o = Vector(offset)
    sc = new_scene(world=(0.10, 0.20, 0.45))
    red = material("CheckerRed", color=(0.8, 0.1, 0.05))
    yellow = material("CheckerYellow", color=(0.9, 0.8, 0.1))
    tiles("CheckerFloor", 12, 16, 1.0, red, yellow, origin=o + Vector((0, 2, 0)))
    sphere(o + Vector((-1.1, 2.2, 1.0)), 1.0, material("Mirror", "glossy", (0.9, 0.9, 0.9)),
           name="MirrorSphere", pass_index=2)
    glass = sphere(o + Vector((0.9, 0.4, 1.1)), 0.8, material("Glass", "glass", (1, 1, 1), 1.5),
                   name="GlassSphere", pass_index=3)
    light("POINT", o + Vector((3.0, -3.0, 7.0)), 3000.0, name="PointLight")
    camera(o + Vector((0.0, -6.0, 2.2)), o + Vector((0.0, 1.0, 0.8)), lens=35.0)
    if name == "whitted":       # two frames for the animation test: the glass sphere moves
        sc.frame_end = 2
        glass.keyframe_insert("location", frame=1)
        glass.location.x += 0.6
        glass.keyframe_insert("location", frame=2)
        sc.frame_set(1)
    save(name)


def cornell():
    new_scene()
    white = material("White", color=(0.73, 0.73, 0.73))
    red = material("Red", color=(0.65, 0.05, 0.05))
    green = material("Green", color=(0.12, 0.45, 0.15))
    plane((0, 1, 0), 2, white, name="Floor", pass_index=1)
    plane((0, 1, 2), 2, white, rot=(math.pi, 0, 0), name="Ceiling", pass_index=1)
    plane((0, 2, 1), 2, white, rot=(math.pi / 2, 0, 0), name="Back", pass_index=1)
    plane((-1, 1, 1), 2, red, rot=(0, math.pi / 2, 0), name="Left", pass_index=2)
    plane((1, 1, 1), 2, green, rot=(0, -math.pi / 2, 0), name="Right", pass_index=3)
    cube((0.35, 0.7, 0.3), 0.6, white, rot=(0, 0, -0.3), name="ShortBox", pass_index=4)
    cube((-0.35, 1.3, 0.6), 0.6, white, rot=(0, 0, 0.3), scale=(1, 1, 2), name="TallBox",
         pass_index=5)
    area = light("AREA", (0, 1, 1.98), 40.0, name="AreaLight", shape="RECTANGLE", size=0.5,
                 size_y=0.4)
    area.visible_camera = False
    camera((0, -2.6, 1.0), (0, 1, 1.0), lens=35.0)
    save("cornell")


def suzanne():
    new_scene(world=(0.05, 0.05, 0.06))
    bpy.ops.mesh.primitive_monkey_add(size=2.0, location=(0, 0, 1.1), rotation=(0.2, 0, 0.5))
    ob = active()
    ob.name = "Suzanne"
    mod = ob.modifiers.new("Subdivision", "SUBSURF")
    mod.levels = mod.render_levels = 2
    bpy.ops.object.shade_smooth()
    link(ob, material("Orange", color=(0.8, 0.35, 0.05)), pass_index=2)
    plane((0, 0, 0), 12, material("Floor", color=(0.6, 0.6, 0.6)), name="Floor", pass_index=1)
    light("SUN", (2, -2, 5), 3.0, name="Sun", target=(0, 0, 0))
    camera((3.5, -5.5, 2.8), (0, 0, 1.0), lens=45.0)
    save("suzanne")


def ortho():
    new_scene(world=(0.02, 0.02, 0.03))
    grey = material("Grey", color=(0.7, 0.7, 0.7))
    plane((0, 0, 0), 10, grey, name="Floor", pass_index=1)
    cube((-1.5, 0, 0.5), 1.0, material("Blue", color=(0.1, 0.2, 0.8)), pass_index=2)
    cube((1.5, 0.5, 0.75), 1.5, material("Gold", "glossy", (0.9, 0.7, 0.3)), rot=(0, 0, 0.4),
         pass_index=3)
    sphere((0, -1.5, 0.6), 0.6, material("White", color=(0.9, 0.9, 0.9)), analytic=False,
           name="MeshSphere", pass_index=4)
    light("SUN", (0, 0, 5), 2.5, name="Sun", target=(1, 2, 0))
    light("POINT", (-3, -3, 3), 400.0, name="Point")
    camera((6, -6, 6), (0, 0, 0.5), type="ORTHO", ortho_scale=7.0)
    save("ortho")


def portrait():
    new_scene(240, 320, world=(0.2, 0.2, 0.25))
    plane((0, 0, 0), 10, material("Floor", color=(0.5, 0.5, 0.5)), name="Floor", pass_index=1)
    colors = [(0.8, 0.1, 0.1), (0.1, 0.7, 0.1), (0.1, 0.2, 0.8)]
    for k, c in enumerate(colors):
        cube((0.3 * k - 0.3, 0, 0.4 + 0.8 * k), 0.8 - 0.15 * k, material(f"Block{k}", color=c),
             rot=(0, 0, 0.3 * k), name=f"Block{k}", pass_index=2 + k)
    light("POINT", (2, -3, 5), 1500.0, name="Point")
    camera((0.5, -6, 1.5), (0, 0, 1.2), lens=40.0, sensor_fit="VERTICAL", sensor_height=24.0,
           shift_x=0.08, shift_y=-0.12)
    save("portrait")


def instancing():
    sc = new_scene(world=(0.05, 0.07, 0.1))
    props = bpy.data.collections.new("Props")
    sc.collection.children.link(props)
    lc = bpy.context.view_layer.layer_collection.children["Props"]
    bpy.context.view_layer.active_layer_collection = lc
    cube((0, 0, 0.3), 0.6, material("Teal", color=(0.1, 0.6, 0.6)), name="PropCube", pass_index=2)
    sphere((0, 0, 0.95), 0.35, material("Chrome", "glossy", (0.85, 0.85, 0.85)), analytic=True,
           name="PropBall", pass_index=3)
    lc.exclude = True                       # only the instances render
    bpy.context.view_layer.active_layer_collection = bpy.context.view_layer.layer_collection
    for i in range(3):
        for j in range(3):
            e = bpy.data.objects.new(f"Inst{i}{j}", None)
            e.instance_type = "COLLECTION"
            e.instance_collection = props
            e.location = (1.6 * (i - 1), 1.6 * (j - 1), 0)
            e.rotation_euler = (0, 0, 0.35 * (i + 3 * j))
            sc.collection.objects.link(e)
    bpy.ops.mesh.primitive_cylinder_add(radius=0.2, depth=0.8, location=(-3.2, 3.0, 0.4))
    ob = active()
    ob.name = "ArrayPosts"
    arr = ob.modifiers.new("Array", "ARRAY")
    arr.count = 6
    arr.relative_offset_displace = (3.0, 0, 0)
    link(ob, material("Brick", color=(0.6, 0.25, 0.15)), pass_index=4)
    plane((0, 0, 0), 12, material("Floor", color=(0.6, 0.6, 0.6)), name="Floor", pass_index=1)
    light("SUN", (0, 0, 5), 3.0, name="Sun", target=(1, 1.5, 0))
    camera((4.5, -6.0, 4.5), (0, 0.5, 0.3), lens=35.0)
    save("instancing")


def diffuse_only():
    new_scene(world=(0.03, 0.03, 0.03))
    plane((0, 0, 0), 10, material("Floor", color=(0.7, 0.7, 0.7)), name="Floor", pass_index=1)
    cube((-1, 0.5, 0.5), 1.0, material("Red", color=(0.7, 0.1, 0.1)), rot=(0, 0, 0.5),
         pass_index=2)
    sphere((1, 0, 0.7), 0.7, material("Blue", color=(0.1, 0.2, 0.7)), analytic=True,
           pass_index=3)
    sphere((0.2, -1.2, 0.35), 0.35, material("Green", color=(0.1, 0.6, 0.1)), analytic=False,
           name="MeshSphere", pass_index=4)
    light("POINT", (-2, -2, 4), 1200.0, name="Point")
    light("SUN", (0, 0, 5), 1.0, name="Sun", target=(-1, 2, 0))
    camera((0, -5.5, 2.5), (0, 0, 0.5), lens=35.0)
    save("diffuse_only")


def glass_block():
    new_scene(world=(0.1, 0.1, 0.12))
    a = material("WallA", color=(0.85, 0.85, 0.85))
    b = material("WallB", color=(0.1, 0.1, 0.5))
    tiles("CheckerWall", 10, 6, 0.5, a, b, origin=(0, 2.5, 1.5), rot=(math.pi / 2, 0, 0))
    plane((0, 0, 0), 10, material("Floor", color=(0.5, 0.5, 0.5)), name="Floor", pass_index=2)
    cube((0, 0, 0.9), 1.4, material("BlockGlass", "glass", (1, 1, 1), 1.5),
         rot=(0.35, 0.25, 0.785), name="GlassBlock", pass_index=3)
    light("POINT", (-2, -3, 5), 1500.0, name="Point")
    camera((1.0, -4.5, 1.6), (0, 0.5, 1.0), lens=40.0)
    save("glass_block")


def spots():
    new_scene()
    plane((0, 0, 0), 10, material("Floor", color=(0.8, 0.8, 0.8)), name="Floor", pass_index=1)
    plane((0, 3, 2), 10, material("Wall", color=(0.8, 0.8, 0.8)), rot=(math.pi / 2, 0, 0),
          name="Wall", pass_index=1)
    sphere((0, 0.5, 0.6), 0.6, material("White", color=(0.9, 0.9, 0.9)), pass_index=2)
    cube((1.8, 1.0, 0.4), 0.8, material("Box", color=(0.9, 0.9, 0.9)), rot=(0, 0, 0.4),
         pass_index=3)
    light("SPOT", (-2.0, -0.5, 4), 1500.0, name="SpotRed", target=(-1.5, 1.0, 0),
          color=(1.0, 0.3, 0.3), spot_size=math.radians(40), spot_blend=0.0)
    light("SPOT", (0, -1.5, 4), 1500.0, name="SpotWhite", target=(0, 0.5, 0),
          spot_size=math.radians(30), spot_blend=0.3)
    light("SPOT", (2.0, -0.5, 4), 1500.0, name="SpotBlue", target=(1.8, 1.5, 0.5),
          color=(0.3, 0.4, 1.0), spot_size=math.radians(55), spot_blend=0.8)
    camera((0, -6, 3), (0, 0.5, 0.8), lens=32.0)
    save("spots")


SCENES = {"whitted": whitted, "cornell": cornell, "suzanne": suzanne, "ortho": ortho,
          "portrait": portrait, "instancing": instancing, "diffuse_only": diffuse_only,
          "glass_block": glass_block, "spots": spots,
          "far_origin": lambda: whitted((1e5, 1e5, 0.0), name="far_origin")}

if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    for name in argv or SCENES:
        SCENES[name]()
