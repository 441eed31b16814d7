"""Shared by the C++ core tests (test_cpp_core.py, test_cpp_bvh.py): the settings they sweep,
float rounding constants, two small scenes and a CppTracer from keyword settings."""
import numpy as np

from raycast_core import Material, RenderSettings, SceneBuilder
from raycast_core.backend_cpp import CppTracer

PRECISIONS = ("float32", "float64")
SPHERE_TESTS = ("robust", "algebraic", "geometric")
TRI_TESTS = ("watertight", "moller_trumbore")
EPS = {"float32": 2.0**-24, "float64": 2.0**-53}


def quad_scene(extra=None):
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("quad")
    v = np.array([(-1, -1, 0), (-1, 1, 0), (1, 1, 0), (1, -1, 0)], float)
    b.add_mesh(v, [(0, 1, 2), (2, 3, 0)])
    if extra:
        extra(b)
    return b.build()


def sphere_scene(center, radius):
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("s")
    b.add_sphere(center, radius)
    return b.build()


def tracer(scene, **kw):
    return CppTracer(scene, RenderSettings(**kw))
