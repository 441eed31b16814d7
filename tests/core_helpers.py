"""Shared by the C++ core tests (test_cpp_core.py, test_cpp_bvh.py): the settings they sweep,
float rounding constants, two small scenes, a CppTracer from keyword settings, the float64
ray-sphere answer (also used by test_robustness_cases.py) and a UV-sphere mesh
(test_cpp_packets.py, test_fuzz_packets.py)."""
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


def line_sphere_f64(o, d, c, r):
    """float64 (hit, nearest root t, discriminant r² − dist(c, line)²) for the given (float32) rays.

    float32 directions are unit only to ~1e-7, which matters for short t next to a large sphere:
    solve a t² − 2 b t + c = 0 with a = |d|² exactly (in float64), stable root form.
    """
    o, d = o.astype(np.float64), d.astype(np.float64)
    a = np.sum(d * d, 1)
    f = o - c
    b = -np.sum(f * d, 1)
    l = f + (b / a)[:, None] * d              # f minus its projection on the line
    disc = r * r - np.sum(l * l, 1)           # r² − (distance from c to the line)²
    cc = np.sum(f * f, 1) - r * r
    t = cc / (b + np.sqrt(a * np.maximum(disc, 0)))   # the near root for b > 0 (sphere ahead)
    return disc > 0, t, disc


def uv_sphere(nv, center=(0, 0, 0), r=1.0):
    """A closed UV-sphere mesh (vertices (V,3), faces (F,3)): nv latitude bands, 2 nv segments."""
    nu = 2 * nv
    th = np.linspace(0, np.pi, nv + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    t, p = np.meshgrid(th, ph, indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    v = np.concatenate([[[0, 0, 1.0]], ring, [[0, 0, -1.0]]]) * r + np.asarray(center, float)
    j = np.arange(nu)
    jn = (j + 1) % nu
    f = [np.stack([np.zeros(nu, int), 1 + j, 1 + jn], 1)]
    for i in range(nv - 2):
        a, b = 1 + i * nu + j, 1 + i * nu + jn
        f += [np.stack([a, a + nu, b], 1), np.stack([b, a + nu, b + nu], 1)]
    last = 1 + (nv - 2) * nu
    f.append(np.stack([last + j, np.full(nu, len(v) - 1), last + jn], 1))
    return v, np.concatenate(f)
