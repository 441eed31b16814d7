"""World export: the scene's world -> constant background radiance (RGB, W/(m^2 sr)).

Input: ``scene.world`` (or None). Output: (color (3,) tuple, warnings).
Background radiance = Background.Color * Background.Strength (Cycles: constant radiance, checked
in shared/docs/blender-conversions.md); without nodes, ``world.color``; no world -> black.
"""
from __future__ import annotations

from .materials import node_tree


def world_color(world):
    warnings: list[str] = []
    if world is None:
        return (0.0, 0.0, 0.0), warnings
    tree = node_tree(world)
    if tree is None:
        return tuple(world.color[:3]), warnings
    outs = [n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputWorld"]
    out = next((n for n in outs if n.is_active_output), outs[0] if outs else None)
    if out is None or not out.inputs["Surface"].is_linked:
        return (0.0, 0.0, 0.0), warnings
    node = out.inputs["Surface"].links[0].from_node
    if node.bl_idname != "ShaderNodeBackground":
        warnings.append(f"world '{world.name}': node '{node.name}' ({node.bl_idname}) is not "
                        "supported; background is black")
        return (0.0, 0.0, 0.0), warnings
    col, strength = node.inputs["Color"], node.inputs["Strength"]
    for s in (col, strength):
        if s.is_linked:
            warnings.append(f"world '{world.name}': input '{s.name}' is linked to "
                            f"'{s.links[0].from_node.name}', which is not supported; using its "
                            "own value")
    k = float(strength.default_value)
    return tuple(max(0.0, k * float(c)) for c in col.default_value[:3]), warnings
