"""Coherent ray packets (cpp/frustum.h, cpp/tracer_packet.h): intersect, intersect_ids and
occluded must give bit-identical results with packets on and off, on coherent batches (where
the packet path is taken: asserted through last_packet_rays) and on batches salted with the
hard cases that make a packet fall back (invalid rays, empty intervals, zero direction
components, mixed signs, origins on surfaces), on scenes with triangles, spheres, planes and
visibility masks. The ray-by-ray path is itself checked against the NumPy reference elsewhere
(test_cpp_vs_reference.py, test_reference_crosscheck.py); here equality is exact, no tolerance:
the packet path runs the same float operations per ray (frustum.h explains why its culling is
conservative).
"""
import numpy as np
import pytest

from core_helpers import tracer, uv_sphere
from raycast_core import Material, SceneBuilder
from raycast_core.scene import VIS_ALL, VIS_CAMERA, VIS_REFLECTION, VIS_SHADOW, VIS_TRANSMISSION


def build(kind, bands=40):
    """A UV-sphere mesh of `bands` latitude bands (about 4 bands^2 triangles), alone ("mesh"),
    split into two objects ("interleaved"), or with more objects ("mixed", "masked")."""
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("mesh")
    v, f = uv_sphere(bands)
    b.add_mesh(v, f if kind != "interleaved" else f[0::2])
    if kind == "interleaved":
        # The same sphere split into two objects by face parity, the second hidden from shadow
        # rays: every leaf mixes both, so visibility must be checked per slot, not only per node.
        b.add_object("odd faces", visibility=VIS_ALL & ~VIS_SHADOW)
        b.add_mesh(v, f[1::2], object_id=1)
    if kind in ("mixed", "masked"):
        # A second mesh sharing edges with nothing, analytic spheres and a floor plane.
        b.add_object("cube-ish", visibility=(VIS_ALL & ~VIS_SHADOW) if kind == "masked" else VIS_ALL)
        v2, f2 = uv_sphere(6, center=(1.6, 0.3, -0.4), r=0.5)
        b.add_mesh(v2, f2, object_id=1)
        b.add_object("balls")
        b.add_sphere((-1.5, 0.2, 0.3), 0.45, object_id=2)
        b.add_sphere((0.2, -1.6, 0.9), 0.3, object_id=2)
        b.add_object("floor")
        b.add_plane((0, 0, -1.2), (0, 0, 1), object_id=3)
    return b.build()


def add_mesh_ball_floor(b, mesh_material=0, ball_material=0):
    """Objects 0-2 of the shading tests: a UV-sphere mesh at the origin, an analytic ball beside
    it and a floor plane under both."""
    b.add_object("mesh")
    v, f = uv_sphere(30)
    b.add_mesh(v, f, material=mesh_material)
    b.add_object("ball")
    b.add_sphere((-1.5, 0.2, 0.3), 0.45, material=ball_material, object_id=1)
    b.add_object("floor")
    b.add_plane((0, 0, -1.2), (0, 0, 1), object_id=2)


def camera(res, origin=(0.0, -3.5, 0.2), half=0.45):
    x, y = np.meshgrid((np.arange(res) + 0.5) / res * 2 - 1, 1 - (np.arange(res) + 0.5) / res * 2)
    d = np.stack([x.ravel() * half, np.ones(x.size), y.ravel() * half], 1)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.tile(origin, (x.size, 1))
    return o, d, np.zeros(x.size), np.full(x.size, np.inf)


def secondary(tr, o, d, light=(2.0, -3.0, 2.5)):
    """Shadow rays to a point light and mirror rays from the primary hits (offset along the
    geometric normal, as the shader does), in pixel order."""
    h = tr.intersect(o, d, 0, np.inf)
    m = h.prim_id >= 0
    n = h.geom_normal[m].astype(np.float64)
    n *= np.where(np.sum(n * d[m], 1) > 0, -1.0, 1.0)[:, None]
    p = h.position[m] + 1e-4 * n
    sd = np.asarray(light) - p
    dist = np.linalg.norm(sd, axis=1)
    sd /= dist[:, None]
    rd = d[m] - 2 * np.sum(d[m] * n, 1)[:, None] * n
    return (p, sd, np.zeros(len(p)), dist), (p, rd, np.zeros(len(p)), np.full(len(p), np.inf))


def salt(o, d, t0, t1, seed=1):
    """Copies with hard cases spread over the batch: every 37th ray NaN, every 41st an empty
    interval, every 43rd with a zero direction component, every 47th reversed (mixed signs),
    every 53rd starting exactly on the unit sphere's surface point it points along."""
    o, d, t0, t1 = (np.array(x, np.float64) for x in (o, d, t0, t1))
    o[::37] = np.nan
    t1[::41] = t0[::41]
    d[::43, 0] = 0.0
    d[::47] *= -1
    d /= np.linalg.norm(np.nan_to_num(d), axis=1, keepdims=True) + (np.linalg.norm(np.nan_to_num(d), axis=1, keepdims=True) == 0)
    o[::53] = -d[::53]
    return o, d, t0, t1


def toggled(tr, flag, counter, fn):
    """fn() with tr.<flag> on, then off (which must leave tr.<counter> at 0); both results and
    the counter after the first call."""
    setattr(tr, flag, True)
    a = fn()
    n = getattr(tr, counter)
    setattr(tr, flag, False)
    b = fn()
    assert getattr(tr, counter) == 0
    setattr(tr, flag, True)
    return a, b, n


def both(tr, fn):
    return toggled(tr, "packets", "last_packet_rays", fn)


def assert_same_hits(tr, o, d, t0, t1, mask=VIS_ALL, flip=both):
    """intersect (every field) and intersect_ids agree with flip's setting on and off; returns
    flip's counter (the same for both calls)."""
    fields = ("t", "prim_id", "object_id", "material", "bary", "position", "position_error",
              "geom_normal", "shading_normal")
    a, b, n_full = flip(tr, lambda: tr.intersect(o, d, t0, t1, mask))
    for f in fields:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    (ta, pa), (tb, pb), n_ids = flip(tr, lambda: tr.intersect_ids(o, d, t0, t1, mask))
    np.testing.assert_array_equal(ta, tb)
    np.testing.assert_array_equal(pa, pb)
    np.testing.assert_array_equal(ta, a.t)
    assert n_ids == n_full
    return n_full


def packets_possible(tr):
    return tr.bvh_info()["node_width"] == 8


@pytest.mark.parametrize("two_level", [False, True])
@pytest.mark.parametrize("kind", ["mesh", "mixed", "masked", "interleaved"])
def test_packets_match_ray_by_ray(kind, two_level):
    from raycast_core import RenderSettings
    from raycast_core.backend_cpp import CppTracer
    # two_level: one BLAS per object run under a top-level BVH (the viewport's and animation's
    # tracer); the packet traverses the top level with the same frustum test.
    tr = CppTracer(build(kind), RenderSettings(precision="float32", threads=2), two_level=two_level)
    assert tr.two_level == two_level
    o, d, t0, t1 = camera(192)
    shadow, mirror = secondary(tr, o, d)
    n_primary = assert_same_hits(tr, o, d, t0, t1)
    n_mirror = assert_same_hits(tr, *mirror)
    occ_a, occ_b, n_shadow = both(tr, lambda: tr.occluded(*shadow))
    np.testing.assert_array_equal(occ_a, occ_b)
    # Camera-only and shadow-only masks (in "masked" the shadow mask excludes object 1).
    assert_same_hits(tr, o, d, t0, t1, VIS_CAMERA)
    a, b, n_masked = both(tr, lambda: tr.occluded(*shadow, mask=VIS_SHADOW))
    np.testing.assert_array_equal(a, b)
    if packets_possible(tr):
        # The coherent batches really took the packet path (most of their rays), also where
        # objects differ in visibility ("masked": children and slots are checked against the mask).
        assert n_primary > 0.5 * len(o)
        assert n_shadow > 0.3 * len(shadow[0])
        assert n_masked > 0.3 * len(shadow[0])
        assert n_mirror > 0
    assert np.count_nonzero(occ_a) > 0 and not occ_a.all()
    all_a, all_b, _ = both(tr, lambda: tr.occluded(*shadow, mask=VIS_ALL))
    np.testing.assert_array_equal(all_a, all_b)
    if kind in ("masked", "interleaved"):
        # Object 1 hides from shadow rays: it occludes some rays under VIS_ALL only.
        assert np.count_nonzero(a) < np.count_nonzero(all_a)


def test_packets_with_hard_cases_in_the_batch():
    tr = tracer(build("mixed"), precision="float32", threads=1)
    o, d, t0, t1 = salt(*camera(80))
    n = assert_same_hits(tr, o, d, t0, t1)
    occ_a, occ_b, _ = both(tr, lambda: tr.occluded(o, d, t0, np.minimum(t1, 5.0)))
    np.testing.assert_array_equal(occ_a, occ_b)
    if packets_possible(tr):
        # Packets holding a salted ray fall back; the clean ones still run as packets.
        assert 0 < n < len(o)


def test_packets_far_from_the_origin_and_tiny_scene():
    # The same mesh translated to 1e4 (float32 spacing ~1e-3 there) and shrunk to 1e-3 units:
    # the frustum bounds are rounded like the per-ray tests, so nothing may change.
    for scale, shift in ((1.0, 1e4), (1e-3, 0.0)):
        b = SceneBuilder()
        b.add_material(Material())
        b.add_object("mesh")
        v, f = uv_sphere(30)
        b.add_mesh(v * scale + shift, f)
        tr = tracer(b.build(), precision="float32")
        o, d, t0, t1 = camera(64, origin=(shift, shift - 3.5 * scale, shift), half=0.4)
        n = assert_same_hits(tr, o, d, t0, t1)
        h = tr.intersect(o, d, t0, t1)
        assert np.count_nonzero(h.prim_id >= 0) > 100
        if packets_possible(tr):
            assert n > 0


@pytest.mark.parametrize("settings", [dict(precision="float64"), dict(triangle_test="moller_trumbore")])
def test_packet_path_does_not_apply(settings):
    tr = tracer(build("mesh"), threads=1, **settings)
    o, d, t0, t1 = camera(48)
    tr.intersect(o, d, t0, t1)
    assert tr.last_packet_rays == 0
    tr.occluded(o, d, t0, t1)
    assert tr.last_packet_rays == 0


def test_incoherent_rays_are_traced_one_by_one():
    tr = tracer(build("mesh"), precision="float32")
    rng = np.random.default_rng(7)
    o = rng.uniform(-1.5, 1.5, (4096, 3))
    d = rng.normal(size=(4096, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    n = assert_same_hits(tr, o, d, np.zeros(4096), np.full(4096, np.inf))
    assert n == 0


def test_shade_camera_packets_match():
    """shade() traces its camera rays in packets: radiance, first-hit passes and ray counts must
    not change (a mirror, glass, two lights and every effect on)."""
    from raycast_core import Light
    from raycast_core.plan import EffectPlan
    b = SceneBuilder()
    b.add_material(Material())
    b.add_material(Material(name="mirror", kind="conductor", color=(0.9, 0.9, 0.9)))
    b.add_material(Material(name="glass", kind="dielectric", ior=1.5, color=(1, 1, 1)))
    add_mesh_ball_floor(b, mesh_material=1, ball_material=2)
    b.add_light(Light(kind="point", position=(2.0, -3.0, 2.5), radiance=(40, 40, 40)))
    b.add_light(Light(kind="sun", direction=(0.3, 0.2, -0.93), radiance=(1, 1, 1)))
    tr = tracer(b.build(), precision="float32", threads=2)
    plan = EffectPlan(shadows=True, shadow_lights=np.array([True, True]), reflection=True, refraction=True,
                      max_depth=4)
    o, d, t0, t1 = camera(128)
    a, c, n = both(tr, lambda: tr.shade(o, d, t0, t1, plan))
    for f in ("radiance", "hit", "t", "position", "normal", "object_id", "material"):
        np.testing.assert_array_equal(getattr(a, f), getattr(c, f), err_msg=f)
    assert a.counts == c.counts and a.counts["reflection"] > 0 and a.counts["refraction"] > 0
    if packets_possible(tr):
        assert n > 0.5 * len(o)


def test_ties_across_leaves_and_rays_starting_on_surfaces():
    """40 stacked copies of one quad grid: every copy lands in its own leaves, every hit is an
    exact tie between copies, and the smallest-id rule must pick the first copy however the
    packet orders the leaves. Then secondary rays that start exactly on the surface they leave
    (no offset, tmin = 0: the self-intersection hard case) inside packets, and a wide camera
    whose packets mix dominant axes (those run the ray-by-ray leaf test inside the packet)."""
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("stack")
    vs, fs, n = [], [], 0
    for _copy in range(40):
        for i in range(4):
            for j in range(4):
                x0, y0 = i * 0.25, j * 0.25
                vs.append([(x0, y0, 0.3), (x0 + 0.25, y0, 0.3), (x0 + 0.25, y0 + 0.25, 0.3), (x0, y0 + 0.25, 0.3)])
                fs += [(n, n + 1, n + 2), (n, n + 2, n + 3)]
                n += 4
    b.add_mesh(np.concatenate(vs), fs)
    tr = tracer(b.build(), precision="float32", threads=2)
    assert tr.bvh_info()["leaves"] >= 40
    x, y = np.meshgrid((np.arange(256) + 0.5) / 256, (np.arange(96) + 0.5) / 96)
    o = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, -1.7)])
    d = np.column_stack([0.02 * (x.ravel() - 0.5), 0.02 * (y.ravel() - 0.5), np.ones(x.size)])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t0, t1 = np.zeros(len(o)), np.full(len(o), np.inf)
    n_rays = assert_same_hits(tr, o, d, t0, t1)
    h = tr.intersect(o, d, t0, t1)
    hit = h.prim_id >= 0
    assert hit.sum() > 0.9 * len(o)
    np.testing.assert_array_equal(h.prim_id[hit], h.prim_id[hit] % 32)   # the first copy
    if packets_possible(tr):
        assert n_rays > 0.5 * len(o)
    # Rays leaving the surface exactly at their hit points, up and down.
    p = h.position[hit].astype(np.float64)
    for sign in (1.0, -1.0):
        dd = np.tile([0.0, 0.0, sign], (len(p), 1)) + 0.01 * (p - 0.5) * [1, 1, 0]
        dd /= np.linalg.norm(dd, axis=1, keepdims=True)
        assert_same_hits(tr, p, dd, np.zeros(len(p)), np.full(len(p), np.inf))
        a, c, _ = both(tr, lambda: tr.occluded(p, dd, np.zeros(len(p)), np.full(len(p), 10.0)))
        np.testing.assert_array_equal(a, c)
    # A wide camera over a sphere: packets near 45 degrees mix the dominant axis of their rays.
    tr2 = tracer(build("mixed"), precision="float32")
    o2, d2, a0, a1 = camera(160, origin=(0.0, -2.6, 0.0), half=1.3)
    assert np.ptp(np.argmax(np.abs(d2), 1)) > 0
    assert_same_hits(tr2, o2, d2, a0, a1)


def cone_groups(origins, centres, spread, rng):
    """Groups of 16 rays (one packet each): group g starts at origins[g] (one point, or 16 points
    when origins has shape (G, 16, 3)) and spreads a 4 x 4 fan of half-width `spread` around
    direction centres[g]."""
    a = (np.arange(4) + 0.5) / 4 * 2 - 1
    fan = np.stack(np.meshgrid(a, a), -1).reshape(16, 2) * spread
    d = np.repeat(centres[:, None, :], 16, 1).astype(np.float64)
    d[:, :, 0] += fan[:, 0]
    d[:, :, 2] += fan[:, 1]
    d += rng.uniform(-1e-3, 1e-3, d.shape)
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    o = origins if origins.ndim == 3 else np.repeat(origins[:, None, :], 16, 1)
    return o.reshape(-1, 3), d.reshape(-1, 3)


@pytest.mark.parametrize("kind", ["mixed", "masked"])
def test_packets_with_mixed_direction_signs(kind):
    """Packets whose rays straddle an axis (frustum.h "Mixed signs": that axis gives no frustum
    bound and the leaf test picks near and far per ray): fans from one point over both x and z
    signs, up to the wider spread allowed for a shared origin, and fans from 16 nearby origins
    straddling x only. Hits, ids and occlusion must equal ray by ray, and most of these rays must
    really take the packet path (before, a sign change anywhere sent the packet ray by ray)."""
    tr = tracer(build(kind), precision="float32", threads=2)
    rng = np.random.default_rng(11)
    G = 96
    centres = np.column_stack([rng.uniform(-0.08, 0.08, G), np.ones(G), rng.uniform(-0.08, 0.08, G)])
    o1, d1 = cone_groups(np.tile([0.0, -3.5, 0.2], (G, 1)) + rng.uniform(-0.5, 0.5, (G, 3)), centres, 0.2, rng)
    near = rng.uniform(-0.02, 0.02, (G, 16, 3)) + np.array([0.1, -3.0, -0.1])
    o2, d2 = cone_groups(near, centres * [1, 1, 0] + [0, 0, 0.3], 0.1, rng)
    for o, d in ((o1, d1), (o2, d2)):
        assert (np.ptp(np.sign(d[:, 0]).reshape(G, 16), 1) > 0).mean() > 0.5   # mixed x signs
        t0, t1 = np.zeros(len(o)), np.full(len(o), np.inf)
        n = assert_same_hits(tr, o, d, t0, t1)
        n_mask = assert_same_hits(tr, o, d, t0, t1, mask=VIS_SHADOW)
        a, c, n_occ = both(tr, lambda: tr.occluded(o, d, t0, np.full(len(o), 4.0), VIS_SHADOW))
        np.testing.assert_array_equal(a, c)
        if packets_possible(tr):
            assert min(n, n_mask, n_occ) > 0.5 * len(o)


@pytest.mark.parametrize("shape,samples", [("area_rect", 4), ("area_disk", 5), ("area_rect", 9)])
def test_area_light_shadow_rays_in_packets(shape, samples):
    """The S x S shadow rays of one shading point towards an area light go to occluded_batch
    together (shade.cpp direct): radiance, passes and ray counts must be those of ray by ray, and
    the shadow rays must really be traced in packets (last_packet_rays counts them). S = 5 and 9
    leave a remainder after whole packets (25 = 16 + 9, 81 = 64 + 16 + 1 in chunks of 64)."""
    from raycast_core import Light
    from raycast_core.plan import EffectPlan
    b = SceneBuilder()
    b.add_material(Material())
    b.add_material(Material(name="shiny", phong=(0.3, 0.3, 0.3), phong_exponent=20.0))
    add_mesh_ball_floor(b, mesh_material=1)
    b.add_light(Light(kind=shape, position=(0.3, -0.4, 3.0), direction=(0, 0, -1), u=(0.8, 0, 0), v=(0, 0.6, 0),
                      radiance=(20, 20, 20), samples=samples))
    tr = tracer(b.build(), precision="float32", threads=2)
    plan = EffectPlan(shadows=True, shadow_lights=np.array([True]), reflection=False, refraction=False, max_depth=1)
    o, d, t0, t1 = camera(96)
    a, c, n = both(tr, lambda: tr.shade(o, d, t0, t1, plan))
    for field in ("radiance", "hit", "t", "position", "normal", "object_id", "material"):
        np.testing.assert_array_equal(getattr(a, field), getattr(c, field), err_msg=field)
    assert a.counts == c.counts and a.counts["shadow"] > 4 * len(o)
    assert (a.radiance > 0).any() and (a.radiance == 0).any()   # lit and shadowed pixels
    if packets_possible(tr):
        assert n - len(o) > 0.5 * a.counts["shadow"]


@pytest.mark.parametrize("with_area", [False, True])
def test_point_light_shadow_rays_in_packets(with_area):
    """The camera hits are shaded a packet at a time and their shadow rays towards every
    single-sample light (point, spot, sun, a 1 x 1 area light) go to occluded_batch together,
    light by light (camera_shading.h shade_camera_rays): radiance, passes and ray counts must be those of
    ray by ray. A light left out of shadow_lights, a light below the floor (no ray) and, with
    with_area, a 3 x 3 area light (traced by direct() itself) must keep their own answers; the
    shadow rays must really go in packets (last_packet_rays counts them)."""
    from raycast_core import Light
    from raycast_core.plan import EffectPlan
    b = SceneBuilder()
    b.add_material(Material())
    b.add_material(Material(name="mirror", kind="conductor", color=(0.9, 0.9, 0.9)))
    b.add_material(Material(name="shiny", phong=(0.3, 0.3, 0.3), phong_exponent=20.0))
    add_mesh_ball_floor(b, mesh_material=2, ball_material=1)
    lights = [Light(kind="point", position=(2.0, -3.0, 2.5), radiance=(40, 40, 40)),
              Light(kind="spot", position=(-1.0, -2.0, 3.0), direction=(0.2, 0.4, -0.9), radiance=(30, 30, 30),
                    spot_cos_half=float(np.cos(0.45)), spot_blend=0.2),
              Light(kind="point", position=(0.5, 0.5, -3.0), radiance=(10, 10, 10)),   # below the floor
              Light(kind="sun", direction=(0.3, 0.2, -0.93), radiance=(1, 1, 1)),
              Light(kind="area_rect", position=(0.3, -0.4, 3.0), direction=(0, 0, -1), u=(0.8, 0, 0), v=(0, 0.6, 0),
                    radiance=(20, 20, 20), samples=1),
              Light(kind="point", position=(-2.0, -1.0, 2.0), radiance=(15, 15, 15))]  # no shadow rays
    if with_area:
        lights.append(Light(kind="area_disk", position=(-0.5, 0.4, 2.5), direction=(0, 0, -1), u=(0.5, 0, 0),
                            v=(0, 0.5, 0), radiance=(20, 20, 20), samples=3))
    for light in lights:
        b.add_light(light)
    shadow_lights = np.ones(len(lights), bool)
    shadow_lights[5] = False
    tr = tracer(b.build(), precision="float32", threads=2)
    plan = EffectPlan(shadows=True, shadow_lights=shadow_lights, reflection=True, refraction=False, max_depth=2)
    o, d, t0, t1 = camera(256)  # fine enough that 16 neighbouring shading points make a packet
    a, c, n = both(tr, lambda: tr.shade(o, d, t0, t1, plan))
    for field in ("radiance", "hit", "t", "position", "normal", "object_id", "material"):
        np.testing.assert_array_equal(getattr(a, field), getattr(c, field), err_msg=field)
    assert a.counts == c.counts and a.counts["reflection"] > 0
    assert a.counts["shadow"] > 3 * a.hit.sum()                   # several lights per shading point
    # The shadows matter: without them some pixels are brighter.
    unshadowed = tr.shade(o, d, t0, t1, EffectPlan(shadows=False, shadow_lights=np.zeros(len(lights), bool),
                                                   reflection=True, refraction=False, max_depth=2))
    assert (unshadowed.radiance > a.radiance).any()
    if packets_possible(tr):
        # Camera rays in packets are at most len(o); the rest counted are shadow rays in packets.
        assert n - len(o) > a.counts["shadow"] * (0.2 if with_area else 0.5)


@pytest.mark.parametrize("lights", [False, True])
def test_camera_hits_reflection_and_refraction_rays_in_packets(lights):
    """The reflection and refraction rays of a packet's camera hits are intersected together,
    kind by kind (camera_shading.h shade_camera_rays): radiance, passes and ray counts must be those of ray
    by ray, over a mirror wall (a triangle grid), a glass mesh, a diffuse mesh and two meshes
    hidden from reflection / transmission rays (each kind keeps its mask), with max_depth 3
    (deeper bounces are shaded ray by ray), and the reflection rays must really go in packets."""
    from raycast_core import Light
    from raycast_core.plan import EffectPlan
    b = SceneBuilder()
    b.add_material(Material())
    b.add_material(Material(name="mirror", kind="conductor", color=(0.9, 0.8, 0.7)))
    b.add_material(Material(name="glass", kind="dielectric", ior=1.5, color=(1, 1, 1)))
    g = np.linspace(-2.5, 2.5, 21)
    gx, gz = np.meshgrid(g, g)
    wall = np.stack([gx.ravel(), 2.0 + 0.2 * gx.ravel(), gz.ravel()], 1)
    q = (np.arange(20)[:, None] * 21 + np.arange(20)[None, :]).ravel()
    b.add_object("mirror wall")
    b.add_mesh(wall, np.concatenate([np.stack([q, q + 1, q + 22], 1), np.stack([q, q + 22, q + 21], 1)]), material=1)
    v, f = uv_sphere(20)
    b.add_object("glass ball")
    b.add_mesh(v * 0.5 + (0.8, -0.5, 0.2), f, material=2, object_id=1)
    b.add_object("diffuse ball")
    b.add_mesh(v * 0.6 + (-0.7, 0.3, 0.0), f, object_id=2)
    b.add_object("floor")
    b.add_plane((0, 0, -1.2), (0, 0, 1), object_id=3)
    # Seen by camera rays but not in mirrors, and not through glass: the secondary rays' masks.
    b.add_object("not in mirrors", visibility=VIS_ALL & ~VIS_REFLECTION)
    b.add_mesh(v * 0.3 + (-0.3, -1.2, 0.9), f, object_id=4)
    b.add_object("not through glass", visibility=VIS_ALL & ~VIS_TRANSMISSION)
    b.add_mesh(v * 0.25 + (0.9, 0.6, 0.3), f, object_id=5)
    if lights:
        b.add_light(Light(kind="point", position=(2.0, -3.0, 2.5), radiance=(40, 40, 40)))
    tr = tracer(b.build(), precision="float32", threads=2)
    plan = EffectPlan(shadows=lights, shadow_lights=np.full(int(lights), True), reflection=True, refraction=True,
                      max_depth=3)
    # In 4 x 4 pixel blocks, as render_tile traces them: neighbouring mirror points then start
    # reflection rays close enough together to make packets.
    r, col = np.divmod(np.arange(128 * 128), 128)
    order = np.argsort(((r // 4) * 32 + col // 4) * 16 + (r % 4) * 4 + col % 4, kind="stable")
    o, d, t0, t1 = (x[order] for x in camera(128))
    a, c, n = both(tr, lambda: tr.shade(o, d, t0, t1, plan))
    for field in ("radiance", "hit", "t", "position", "normal", "object_id", "material"):
        np.testing.assert_array_equal(getattr(a, field), getattr(c, field), err_msg=field)
    assert a.counts == c.counts and a.counts["reflection"] > 0.2 * len(o) and a.counts["refraction"] > 0
    if packets_possible(tr) and not lights:
        # No shadow rays: what the count holds beyond the camera rays are secondary rays.
        assert n - len(o) > 0.5 * a.counts["reflection"]


@pytest.mark.parametrize("tmax", [np.inf, 100.0])
def test_packet_mixed_on_every_axis(tmax):
    """Regression (review of the mixed-sign packets): 16 rays from one point whose directions are
    mixed in sign on all three axes (non-unit, |d| = 0.17, so the spread limit passes) and
    tmax = inf. No axis then rejected the empty child slots (box +inf..-inf, ref 0 = the root), the
    root was entered again and again and the stack overflowed (segfault). Results must equal ray
    by ray."""
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("s")
    b.add_sphere((0, 0, 0), 1.0, object_id=0)
    b.add_sphere((3, 0, 0), 1.0, object_id=0)
    v, f = uv_sphere(8, center=(0.0, -4.0, 0.0), r=0.5)
    b.add_mesh(v, f, object_id=0)
    tr = tracer(b.build(), precision="float32", threads=1)
    s = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)] * 2, float)
    o = np.tile([0.0, -5.0, 0.0], (16, 1))
    for d in (0.1 * s, 0.1 * s + [0, 0.01, 0]):
        t0, t1 = np.zeros(16), np.full(16, tmax)
        assert_same_hits(tr, o, d, t0, t1)
        a, c, n = both(tr, lambda: tr.occluded(o, d, t0, t1))
        np.testing.assert_array_equal(a, c)
        if packets_possible(tr):
            assert n == 16


@pytest.mark.parametrize("kind", ["mesh", "mixed"])
def test_packets_over_a_fine_mesh(kind):
    """A packet over a mesh much finer than its rays' spacing reaches many small leaves with one
    or two of its rays each; those leaves test ray by ray (test_pack, 4 triangles per test)
    instead of in the lanes (tracer_packet.h packet_blas). Same hits as ray by ray, for closest
    hit, ids and occlusion, with and without spheres and planes in the scene."""
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("fine")
    v, f = uv_sphere(160)
    b.add_mesh(v, f)
    if kind == "mixed":
        b.add_object("balls")
        b.add_sphere((-1.2, -1.0, 0.3), 0.3, object_id=1)
        b.add_object("floor")
        b.add_plane((0, 0, -1.2), (0, 0, 1), object_id=2)
    tr = tracer(b.build(), precision="float32", threads=2)
    assert tr.bvh_info()["primitives"] > 50000
    o, d, t0, t1 = camera(200)
    n = assert_same_hits(tr, o, d, t0, t1)
    (so, sd, s0, s1), refl = secondary(tr, o, d)
    a, c, n_occ = both(tr, lambda: tr.occluded(so, sd, s0, s1))
    np.testing.assert_array_equal(a, c)
    assert a.any() and not a.all()
    n_refl = assert_same_hits(tr, *refl)
    if packets_possible(tr):
        assert n > 0.5 * len(o) and n_occ > 0.3 * len(so) and n_refl > 0
