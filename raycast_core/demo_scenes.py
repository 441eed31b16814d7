"""Bundled bpy-free scene descriptions (the same scenes blend_files/make_scenes.py builds in Blender).

Each function returns ``(Scene, camera)``. Units are Blender's (metres, watts) converted with
``units.py``; the camera follows Blender's conventions (``camera.py``).
"""
from __future__ import annotations

import math

import numpy as np

from . import units
from .camera import PerspectiveCamera
from .scene import Light, Material, SceneBuilder


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """world_from_camera (4,4) for a Blender camera at ``eye`` looking at ``target`` (camera -Z)."""
    eye = np.asarray(eye, float)
    forward = np.asarray(target, float) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, forward)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, cam_up, -forward, eye
    return m


def checker_floor(builder: SceneBuilder, object_id: int, mat_a: int, mat_b: int, size: float = 8.0,
                  tiles: int = 8, z: float = 0.0, offset=(0.0, 0.0, 0.0)) -> None:
    """A square floor of tiles x tiles quads (two triangles each) alternating two materials."""
    step = size / tiles
    g = np.arange(tiles + 1) * step - size / 2
    xs, ys = np.meshgrid(g, g, indexing="xy")
    verts = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, z)], 1) + np.asarray(offset, float)
    tris, mats = [], []
    for j in range(tiles):
        for i in range(tiles):
            a = j * (tiles + 1) + i
            b, c, d = a + 1, a + tiles + 2, a + tiles + 1
            m = mat_a if (i + j) % 2 == 0 else mat_b
            tris += [(a, b, c), (c, d, a)]
            mats += [m, m]
    builder.add_mesh(verts, np.array(tris, np.int32), material=np.array(mats), object_id=object_id,
                     name="floor")


def whitted_scene(width: int = 640, height: int = 480, offset=(0.0, 0.0, 0.0)):
    """Checker floor, mirror sphere, glass sphere, one point light (Whitted 1980's set-up).

    ``offset`` translates the whole scene and camera (for the far-from-origin hard case).
    """
    off = np.asarray(offset, float)
    b = SceneBuilder()
    white = b.add_material(Material("checker_white", "diffuse", (0.8, 0.8, 0.8)))
    red = b.add_material(Material("checker_red", "diffuse", (0.8, 0.1, 0.1)))
    mirror = b.add_material(Material("mirror", "conductor", (0.9, 0.9, 0.9)))
    glass = b.add_material(Material("glass", "dielectric", (1.0, 1.0, 1.0), ior=1.5))
    floor = b.add_object("Floor")
    checker_floor(b, floor, white, red, offset=off)
    b.add_sphere(off + (-0.9, 0.6, 1.0), 1.0, mirror, b.add_object("MirrorSphere", pass_index=1),
                 name="MirrorSphere")
    b.add_sphere(off + (1.1, -0.6, 0.8), 0.8, glass, b.add_object("GlassSphere", pass_index=2),
                 name="GlassSphere")
    power = units.blender_power(1000.0)
    b.add_light(Light("point", position=tuple(off + (2.0, -2.0, 4.0)),
                      radiance=tuple(units.point_intensity(power)), name="Light"))
    b.set_world((0.05, 0.08, 0.12))
    cam = PerspectiveCamera(world_from_camera=look_at(off + (0.0, -7.0, 3.2), off + (0.0, 0.0, 0.8)),
                            width=width, height=height, lens=35.0, clip_start=0.1, clip_end=100.0)
    return b.build(), cam


def diffuse_scene(width: int = 320, height: int = 240):
    """Diffuse-only: two spheres on a plane under a point light (no reflection or refraction)."""
    b = SceneBuilder()
    grey = b.add_material(Material("grey", "diffuse", (0.7, 0.7, 0.7)))
    blue = b.add_material(Material("blue", "diffuse", (0.2, 0.3, 0.8)))
    b.add_plane((0, 0, 0), (0, 0, 1), grey, b.add_object("Ground"))
    b.add_sphere((-0.8, 0, 0.7), 0.7, blue, b.add_object("Left"))
    b.add_sphere((0.9, 0.3, 0.5), 0.5, grey, b.add_object("Right"))
    b.add_light(Light("point", position=(1.5, -2.0, 3.5),
                      radiance=tuple(units.point_intensity(units.blender_power(800.0)))))
    cam = PerspectiveCamera(world_from_camera=look_at((0, -6, 2.5), (0, 0, 0.5)), width=width,
                            height=height, lens=40.0)
    return b.build(), cam
