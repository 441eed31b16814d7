"""Differential fuzzing of the packet paths of shading (cpp/camera_shading.h, cpp/tile.h): random
scenes, plans and cameras, each shaded with packets on (2 threads) and off (1 thread, ray by ray).

Scenes mix triangle grids and balls, analytic spheres and planes, random visibility masks,
diffuse / Phong / emissive / mirror / glass materials (zero colours, ior 1 and below 1 included)
and 0-5 lights of every kind (area lights of 1 x 1 to 3 x 3 samples, some casting no shadow).
Expected: every returned array and every ray count bit-identical, because the packet path must
answer each ray as the ray-by-ray path does. Seeded; 60 scenes in a few seconds (also run
under the sanitizers by scripts/sanitize.sh). A broad net, not a precise one: with the shadow
answers all replaced by "visible", 6 of the 60 scenes fail; with the secondary rays traced under
the camera mask, 2 do (measured). The targeted tests in test_cpp_packets.py and test_cpp_film.py
fail on both.
"""
import numpy as np
import pytest

import raycast_core as rc
from raycast_core import Light, Material, RenderSettings, SceneBuilder, demo_scenes
from raycast_core.plan import EffectPlan

from core_helpers import uv_sphere

_core = pytest.importorskip("raycast_core._core")
from raycast_core.backend_cpp import CppTracer, camera_frame  # noqa: E402

SHADE_FIELDS = ("radiance", "hit", "t", "position", "normal", "object_id", "material")


def _rotation(rng):
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    return q


def _grid(n):
    """An n x n vertex grid in the unit square of z = 0, two triangles per cell."""
    g = np.linspace(-1.0, 1.0, n)
    gx, gy = np.meshgrid(g, g)
    v = np.stack([gx.ravel(), gy.ravel(), np.zeros(n * n)], 1)
    q = (np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]).ravel()
    return v, np.concatenate([np.stack([q, q + 1, q + n + 1], 1), np.stack([q, q + n + 1, q + n], 1)])


def _colour(rng):
    return (0.0, 0.0, 0.0) if rng.random() < 0.15 else tuple(float(x) for x in rng.random(3))


def _scene(rng):
    b = SceneBuilder()
    n_mat = int(rng.integers(1, 5))
    for i in range(n_mat):
        kind = str(rng.choice(["diffuse", "conductor", "dielectric"], p=[0.5, 0.25, 0.25]))
        b.add_material(Material(name=f"m{i}", kind=kind, color=_colour(rng), ior=float(rng.choice([1.0, 1.5, 0.7])),
                                emission=tuple(float(x) for x in rng.random(3)) if rng.random() < 0.2 else (0, 0, 0),
                                phong=(0.3, 0.3, 0.3) if rng.random() < 0.3 else (0, 0, 0), phong_exponent=20.0))
    for k in range(int(rng.integers(1, 6))):
        vis = 0xFF if rng.random() < 0.7 else int(rng.integers(0, 16))
        obj = b.add_object(f"o{k}", visibility=vis)
        mat = int(rng.integers(0, n_mat))
        c = rng.uniform(-1.5, 1.5, 3)
        size = float(rng.uniform(0.3, 2.0))
        shape = rng.choice(["grid", "ball", "sphere", "plane"], p=[0.35, 0.35, 0.2, 0.1])
        if shape == "grid":
            v, f = _grid(int(rng.integers(3, 10)))
            b.add_mesh(v @ _rotation(rng).T * size + c, f, material=mat, object_id=obj)
        elif shape == "ball":
            v, f = uv_sphere(int(rng.integers(4, 10)))
            b.add_mesh(v * size + c, f, material=mat, object_id=obj)
        elif shape == "sphere":
            b.add_sphere(tuple(c), 0.7 * size, mat, obj)
        else:
            n = rng.standard_normal(3)
            n /= np.linalg.norm(n)
            b.add_plane(tuple(c - 2 * n), tuple(n), mat, obj)
    n_lights = int(rng.integers(0, 6))
    for _ in range(n_lights):
        d = rng.standard_normal(3)
        d /= np.linalg.norm(d)
        b.add_light(Light(kind=str(rng.choice(["point", "spot", "sun", "area_rect", "area_disk"])),
                          position=tuple(rng.uniform(-3, 3, 3) + (0, 0, 2)), direction=tuple(d),
                          radiance=tuple(rng.random(3) * 20), spot_cos_half=float(rng.uniform(-1, 0.99)),
                          spot_blend=float(rng.choice([0.0, 0.3])), u=tuple(rng.standard_normal(3) * 0.4),
                          v=tuple(rng.standard_normal(3) * 0.4), cast_shadow=bool(rng.random() < 0.85),
                          samples=int(rng.choice([1, 1, 2, 3]))))
    b.set_world(tuple(float(x) for x in rng.random(3) * 0.3))
    return b.build(), n_lights


def _camera_rays(rng, res=48):
    """res x res pinhole rays towards the scene, in 4 x 4 pixel blocks (as render_tile traces
    them) or, for one scene in five, in scanline order."""
    r, col = np.divmod(np.arange(res * res), res)
    half = rng.uniform(0.3, 0.9)
    d = np.stack([((col + 0.5) / res * 2 - 1) * half, np.ones(r.size), (1 - (r + 0.5) / res * 2) * half], 1)
    R = _rotation(rng) if rng.random() < 0.3 else np.eye(3)
    d = d @ R.T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.tile(-4.5 * R[:, 1], (r.size, 1))
    order = np.argsort(((r // 4) * (res // 4) + col // 4) * 16 + (r % 4) * 4 + col % 4, kind="stable")
    if rng.random() < 0.2:
        order = np.arange(r.size)
    return o[order], d[order], np.zeros(r.size), np.full(r.size, np.inf)


@pytest.mark.parametrize("seed", range(60))
def test_packets_shade_and_tile_like_ray_by_ray(seed):
    rng = np.random.default_rng(1000 + seed)
    scene, n_lights = _scene(rng)
    precision = "float64" if rng.random() < 0.25 else "float32"
    plan = EffectPlan(shadows=bool(rng.random() < 0.8), shadow_lights=rng.random(n_lights) < 0.8,
                      reflection=bool(rng.random() < 0.8), refraction=bool(rng.random() < 0.8),
                      max_depth=int(rng.integers(0, 4)))
    tracer = CppTracer(scene, RenderSettings(precision=precision, threads=2))

    def both(fn):
        tracer.threads, tracer.packets = 2, True
        a = fn()
        tracer.threads, tracer.packets = 1, False
        return a, fn()

    o, d, t0, t1 = _camera_rays(rng)
    a, b = both(lambda: tracer.shade(o, d, t0, t1, plan))
    for field in SHADE_FIELDS:
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    assert a.counts == b.counts

    spp = int(rng.choice([1, 2, 3]))
    w, h = int(rng.integers(9, 30)), int(rng.integers(9, 30))
    eye = tuple(rng.uniform(-1, 1, 3) + (0, -6, 1.5))
    cam = rc.PerspectiveCamera(world_from_camera=demo_scenes.look_at(eye, tuple(rng.uniform(-0.5, 0.5, 3))),
                               width=w, height=h, lens=float(rng.uniform(20, 50)))
    x0, y0 = int(rng.integers(0, w // 2)), int(rng.integers(0, h // 2))
    rect = (x0, y0, int(rng.integers(x0 + 1, w + 1)), int(rng.integers(y0 + 1, h + 1)))
    settings = RenderSettings(precision=precision, samples=spp)
    tile_plan = EffectPlan(shadows=plan.shadows, shadow_lights=plan.shadow_lights, reflection=plan.reflection,
                           refraction=plan.refraction, max_depth=plan.max_depth, samples=spp)
    ta, tb = both(lambda: tracer.render_tile(camera_frame(cam), rect, tile_plan, settings))
    for x, y in zip(ta[:7], tb[:7]):
        np.testing.assert_array_equal(x, y)
    assert ta.counts == tb.counts
