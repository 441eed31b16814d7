"""Material export: Blender materials (node trees) -> raycast_core ``Material`` (Whitted kinds).

Input: a bpy Material (or None). Output: a material index in the SceneBuilder, plus warnings.
The surface shader linked to the active Material Output is mapped as:

* Diffuse BSDF                  -> diffuse, colour = Color
* Glossy BSDF (``ShaderNodeBsdfAnisotropic`` in 4.0+, ``ShaderNodeBsdfGlossy`` in 3.x)
                                -> conductor (perfect mirror), reflectance = Color
* Glass BSDF                    -> dielectric, tint = Color, ior = IOR
* Emission                      -> black diffuse + emission = Color * Strength
* Principled BSDF               -> conductor if Metallic >= 0.5, else dielectric if Transmission
                                   >= 0.5 (ior = IOR), else diffuse (Base Color); plus emission =
                                   Emission Color * Emission Strength
Anything else (Mix/Add Shader, groups, other BSDFs, textures other than Checker) falls back to
its closest Whitted material and is reported BY NAME in the warnings. A Checker Texture feeding a
colour is approximated by its first colour (warned). Roughness > 0 is ignored (warned).
"""
from __future__ import annotations

from raycast_core import Material

GLOSSY_IDS = ("ShaderNodeBsdfAnisotropic", "ShaderNodeBsdfGlossy")


def node_tree(idblock):
    """The node tree in use: always in 5.0+ (``use_nodes`` is deprecated), else if use_nodes."""
    import bpy
    if bpy.app.version < (5, 0, 0) and not getattr(idblock, "use_nodes", True):
        return None
    return idblock.node_tree


def _output_node(tree):
    outs = [n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputMaterial"]
    for n in outs:
        if n.is_active_output and getattr(n, "target", "ALL") in ("ALL", "CYCLES"):
            return n
    return outs[0] if outs else None


def _linked_node(socket):
    """The node feeding ``socket`` (through reroutes), or None."""
    if not socket.is_linked:
        return None
    node = socket.links[0].from_node
    while node is not None and node.bl_idname == "NodeReroute":
        node = node.inputs[0].links[0].from_node if node.inputs[0].is_linked else None
    return node


def _input(node, *names):
    for name in names:
        s = node.inputs.get(name)
        if s is not None:
            return s
    return None


class MaterialExporter:
    """Caches one Whitted material per Blender material; ``index(mat)`` adds it to the builder."""

    def __init__(self, builder, warnings: list):
        self.builder = builder
        self.warnings = warnings
        self._index: dict = {}

    def _warn(self, mat_name, text):
        self.warnings.append(f"material '{mat_name}': {text}")

    def _color(self, mat_name, node, *names, default=(0.8, 0.8, 0.8)):
        s = _input(node, *names)
        if s is None:
            return tuple(default)
        src = _linked_node(s)
        if src is not None:
            if src.bl_idname == "ShaderNodeTexChecker":
                c1 = src.inputs.get("Color1")
                self._warn(mat_name, f"Checker Texture '{src.name}' on {node.name}.{s.name} "
                           "approximated by its first colour")
                return tuple(c1.default_value[:3]) if c1 is not None else tuple(default)
            if src.bl_idname == "ShaderNodeRGB":
                return tuple(src.outputs[0].default_value[:3])
            self._warn(mat_name, f"node '{src.name}' ({src.bl_idname}) feeding {node.name}."
                       f"{s.name} is not supported; using the socket's own value")
        v = s.default_value
        return tuple(v[:3]) if hasattr(v, "__len__") else (float(v),) * 3

    def _float(self, mat_name, node, *names, default=0.0):
        s = _input(node, *names)
        if s is None:
            return float(default)
        if s.is_linked:
            src = _linked_node(s)
            self._warn(mat_name, f"node '{getattr(src, 'name', '?')}' feeding {node.name}.{s.name} "
                       "is not supported; using the socket's own value")
        return float(s.default_value)

    def _rough(self, name, node):
        r = self._float(name, node, "Roughness")
        if r > 1e-6:
            self._warn(name, f"{node.name}: roughness {r:.3g} ignored (Whitted surfaces are smooth)")

    def _from_shader(self, name, node, depth=0) -> Material:
        idn = node.bl_idname
        if idn == "ShaderNodeBsdfDiffuse":
            return Material(name, "diffuse", self._color(name, node, "Color"))
        if idn in GLOSSY_IDS:
            self._rough(name, node)
            return Material(name, "conductor", self._color(name, node, "Color"))
        if idn == "ShaderNodeBsdfGlass":
            self._rough(name, node)
            return Material(name, "dielectric", self._color(name, node, "Color", default=(1, 1, 1)),
                            ior=self._float(name, node, "IOR", default=1.45))
        if idn == "ShaderNodeEmission":
            c = self._color(name, node, "Color", default=(1, 1, 1))
            k = self._float(name, node, "Strength", default=1.0)
            return Material(name, "diffuse", (0.0, 0.0, 0.0), emission=tuple(k * x for x in c))
        if idn == "ShaderNodeBsdfPrincipled":
            base = self._color(name, node, "Base Color")
            metallic = self._float(name, node, "Metallic")
            trans = self._float(name, node, "Transmission Weight", "Transmission")
            ec = self._color(name, node, "Emission Color", "Emission", default=(0, 0, 0))
            es = self._float(name, node, "Emission Strength", default=1.0)
            emission = tuple(max(0.0, es * x) for x in ec)
            if 0.0 < metallic < 1.0 or 0.0 < trans < 1.0:
                self._warn(name, f"Principled '{node.name}': metallic {metallic:.3g} / transmission "
                           f"{trans:.3g} rounded to the nearest pure Whitted material")
            if metallic >= 0.5:
                self._rough(name, node)
                return Material(name, "conductor", base, emission=emission)
            if trans >= 0.5:
                self._rough(name, node)
                return Material(name, "dielectric", base, emission=emission,
                                ior=self._float(name, node, "IOR", default=1.45))
            return Material(name, "diffuse", base, emission=emission)
        # Unsupported: the closest Whitted material, reported by name.
        if idn == "ShaderNodeMixShader" and depth < 8:
            fac = self._float(name, node, "Fac", default=0.5)
            a, b = _linked_node(node.inputs[1]), _linked_node(node.inputs[2])
            pick = b if (fac >= 0.5 and b is not None) or a is None else a
            self._warn(name, f"Mix Shader '{node.name}' is not supported; rendered as its "
                       f"{'second' if pick is b else 'first'} shader"
                       f"{' ' + repr(pick.name) if pick is not None else ''}")
            return self._from_shader(name, pick, depth + 1) if pick is not None else Material(name)
        if idn == "ShaderNodeAddShader" and depth < 8:
            a = _linked_node(node.inputs[0]) or _linked_node(node.inputs[1])
            self._warn(name, f"Add Shader '{node.name}' is not supported; rendered as its first "
                       "shader")
            return self._from_shader(name, a, depth + 1) if a is not None else Material(name)
        kind = "dielectric" if idn in ("ShaderNodeBsdfRefraction",) else "diffuse"
        color = self._color(name, node, "Color", "Base Color") if node.inputs else (0.8, 0.8, 0.8)
        self._warn(name, f"shader node '{node.name}' ({idn}) is not supported; rendered as {kind}")
        return Material(name, kind, color)

    def convert(self, mat) -> Material:
        name = mat.name
        tree = node_tree(mat)
        if tree is None:
            c = tuple(mat.diffuse_color[:3])
            kind = "conductor" if getattr(mat, "metallic", 0.0) >= 0.5 else "diffuse"
            return Material(name, kind, c)
        out = _output_node(tree)
        node = _linked_node(out.inputs["Surface"]) if out is not None else None
        if node is None:
            self._warn(name, "no shader connected to the Material Output; rendered black")
            return Material(name, "diffuse", (0.0, 0.0, 0.0))
        return self._from_shader(name, node)

    def index(self, mat) -> int:
        """Builder index for a bpy Material (None -> the default grey diffuse)."""
        key = None if mat is None else mat.name_full
        if key not in self._index:
            m = Material("(default)") if mat is None else self.convert(mat)
            self._index[key] = self.builder.add_material(m)
        return self._index[key]
