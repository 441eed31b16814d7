"""The C++ film path (cpp/sampler.h, camera_rays.h, film.h, tile.h) against its NumPy oracle.

Every input is seeded. Tolerances, and why:
* sample positions: bit-identical. Integer hashing is exact and each float64 operation is the one
  NumPy does, in its order (the build uses -ffp-contract=off).
* camera rays (float64): origins bit-identical (elementwise operations in NumPy's order);
  directions within 1 ulp (the same operations, but |d| comes from np.linalg.norm, a reduction
  whose order NumPy does not promise; it is bit-identical on the project machine); tmin, tmax
  within 4 ulps: cos = d . forward is summed in the same order on both sides (camera.py no longer
  calls BLAS for it), so only a 1-ulp direction can move cos by an ulp or two, then one division.
* splat and whole renders, box filter: bit-identical. Same samples, the rays rounded to the tracer
  precision (a 1-ulp float64 difference survives rounding to float32 only with probability
  about 2^-29 per component), the same shader, and the splat sums in NumPy's order.
* Blackman-Harris: relative 2^-21 (4 float32 ulps). Its weights call cos: std::cos here, np.cos
  in NumPy; they agree bit for bit on the project machine, but NumPy may use its own SIMD cos
  elsewhere (an ulp apart in a weight, an ulp or two in a float32 pixel).
"""
import math

import numpy as np
import pytest

import raycast_core as rc
from raycast_core import demo_scenes, renderer
from raycast_core.sampling import pixel_samples
from raycast_core.renderer import _splat

_core = pytest.importorskip("raycast_core._core")
from raycast_core.backend_cpp import CppTracer, camera_frame  # noqa: E402

BH_RTOL = 2.0**-21
PASSES = ("combined", "depth", "normal", "object_index", "object_id", "material_index")


def ulps(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return np.max(np.abs(a - b) / np.spacing(np.maximum(np.abs(a), np.abs(b))), initial=0.0)


def cameras(w=37, h=23):
    scene, persp = demo_scenes.whitted_scene(w, h)
    m = demo_scenes.look_at((1.0, -6.0, 4.0), (0.0, 0.0, 0.8))
    shifted = rc.PerspectiveCamera(world_from_camera=m, width=w, height=h, lens=28.0, sensor_fit="VERTICAL",
                                   shift_x=0.1, shift_y=-0.05, pixel_aspect=(1.0, 1.3), clip_start=0.5)
    ortho = rc.OrthographicCamera(world_from_camera=m, width=w, height=h, ortho_scale=7.0, shift_x=-0.08,
                                  shift_y=0.04, clip_start=0.01, clip_end=50.0)
    return scene, {"perspective": persp, "perspective_shifted": shifted, "orthographic": ortho}


# --- sample positions ------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 9, 16, 17, 64])
@pytest.mark.parametrize("seed", [0, 123, 2**63 + 5])
def test_sample_positions_are_bit_identical(n, seed):
    want = pixel_samples(3, 5, 70, 41, n, seed)
    got = _core.pixel_samples(3, 5, 70, 41, n, seed)
    for name, a, b in zip(("px", "py", "rows", "cols"), want, got):
        assert a.dtype == b.dtype and np.array_equal(a, b), name


def test_n_rooks_permutes_the_y_strata():
    # Not vacuous: with n = 5 the y strata are shuffled per pixel (not the identity order).
    px, py, rows, cols = _core.pixel_samples(0, 0, 8, 8, 5, 7)
    strata = np.floor((py - rows) * 5).astype(int).reshape(-1, 5)
    assert all(sorted(s) == list(range(5)) for s in strata)
    assert np.mean([list(s) != list(range(5)) for s in strata]) > 0.9


# --- camera rays -----------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["perspective", "perspective_shifted", "orthographic"])
def test_camera_rays_match_generate_rays(kind):
    cam = cameras()[1][kind]
    rng = np.random.default_rng(11)
    px = np.concatenate([rng.uniform(0, cam.width, 4000), [0.0, cam.width, 0.5]])
    py = np.concatenate([rng.uniform(0, cam.height, 4000), [cam.height, 0.0, 0.5]])
    want = cam.generate_rays(px, py)
    o, d, t0, t1 = _core.camera_rays(camera_frame(cam), px, py)
    assert np.array_equal(o, want.origins)
    assert ulps(d, want.directions) <= 1
    assert ulps(t0, want.tmin) <= 4 and ulps(t1, want.tmax) <= 4


def test_panoramic_cameras_have_no_cpp_frame():
    assert camera_frame(rc.PanoramicCamera(width=4, height=2)) is None


# --- splat -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind,width", [("box", 1.5), ("blackman_harris", 1.5), ("blackman_harris", 0.7),
                                        ("blackman_harris", 3.7)])
@pytest.mark.parametrize("rect", [(0, 0, 9, 7), (5, 3, 14, 11), (11, 8, 17, 13)])
@pytest.mark.parametrize("n", [1, 4, 5])
def test_splat_matches_numpy(kind, width, rect, n):
    W, H = 17, 13                                     # the last rect touches the right/bottom border
    x0, y0, x1, y1 = rect
    margin = max(0, math.ceil(renderer.filter_radius(kind, width) - 0.5))
    ext = max(0, x0 - margin), max(0, y0 - margin), min(W, x1 + margin), min(H, y1 + margin)
    px, py, rows, cols = pixel_samples(*ext, n, 5)
    rng = np.random.default_rng(3)
    values = np.concatenate([rng.uniform(0, 4, (len(px), 3)), rng.integers(0, 2, (len(px), 1))], 1)
    want = _splat(px, py, rows, cols, values, rect, margin, kind, width)
    got = _core.splat(px, py, values, *rect, W, H, n, 0 if kind == "box" else 1, width)
    assert got.shape == want.shape == (y1 - y0, x1 - x0, 4) and got.dtype == np.float32
    if kind == "box":
        assert np.array_equal(got, want)
    else:
        np.testing.assert_allclose(got, want, rtol=BH_RTOL, atol=0)


# --- whole renders: the C++ tile path vs the NumPy path -----------------------------------------------
@pytest.fixture
def spy(monkeypatch):
    calls = []
    orig = CppTracer.render_tile_into
    monkeypatch.setattr(CppTracer, "render_tile_into", lambda self, *a: calls.append(a[1]) or orig(self, *a))
    return calls


def _passes(W, H, fill):
    """Frame passes as render() allocates them, pre-filled with `fill`."""
    return (np.full((H, W, 4), fill, np.float32), np.full((H, W), fill, np.float32),
            np.full((H, W, 3), fill, np.float32), np.full((H, W), fill, np.float32),
            np.full((H, W), int(fill), np.int32), np.full((H, W), int(fill), np.int32))


@pytest.mark.parametrize("n,transparent", [(1, False), (4, True)])
@pytest.mark.parametrize("rect", [(0, 0, 37, 23), (30, 16, 37, 23), (3, 5, 4, 6)])
def test_render_tile_into_writes_what_render_writes(n, transparent, rect):
    """render_tile_into (cpp/frame_passes.h) writes the tile's pixels of every pass exactly as
    renderer._write_tile writes render_tile's TileResult (background depth, -1 ids and the
    object's pass index), and no pixel outside the tile."""
    scene, cams = cameras()
    cam = cams["perspective_shifted"]
    s = rc.RenderSettings(samples=n, transparent_film=transparent, seed=4)
    tr = CppTracer(scene, s)
    plan = rc.plan_effects(scene, s)
    pidx = np.array([3, 0, 7], np.int32)[:len(scene.object_pass_index)]
    got, want = _passes(37, 23, 9.0), _passes(37, 23, 9.0)
    counts, seconds = tr.render_tile_into(camera_frame(cam), rect, plan, s, got, pidx, renderer.BACKGROUND_DEPTH)
    t = tr.render_tile(camera_frame(cam), rect, plan, s)
    renderer._write_tile(want, pidx, rect, t.hit, t.depth, t.normal, t.object_id, t.material, t.rgba)
    if rect == (0, 0, 37, 23):                            # the whole frame: hits and misses,
        assert 0 < t.hit.sum() < t.hit.size              # and objects of both non-zero indices
        assert np.any(want[3] == 3) and np.any(want[3] == 7)
    for g, w in zip(got, want):                            # bit for bit (-0.0 is not 0.0 here)
        assert np.array_equal(g.view(np.uint32), w.view(np.uint32))
    assert counts == t.counts and set(seconds) == set(t.seconds)
    got = _passes(37, 23, 9.0)
    tr.render_tile_into(camera_frame(cam), rect, plan, s, got, None, renderer.BACKGROUND_DEPTH)
    x0, y0, x1, y1 = rect
    assert np.all(got[3][y0:y1, x0:x1] == 0) and np.all(got[3][:y0] == 9.0)   # no pass index: 0


def test_render_tile_into_rejects_bad_passes():
    scene, cams = cameras()
    s = rc.RenderSettings(samples=1)
    tr = CppTracer(scene, s)
    plan, frame = rc.plan_effects(scene, s), camera_frame(cams["perspective"])

    def call(passes, pidx=None):
        return tr.render_tile_into(frame, (0, 0, 8, 8), plan, s, passes, pidx, 1e10)
    good = _passes(37, 23, 0.0)
    call(good)
    cases = [
        (0, np.zeros((23, 37, 3), np.float32), "combined: dimension 2 must be 4"),
        (1, np.zeros((22, 37), np.float32), "depth: dimension 0 must be 23"),
        (1, np.zeros((23, 36), np.float32), "depth: dimension 1 must be 37"),
        (2, np.zeros((23, 37, 3), np.float64), "normal: expected dtype float32"),
        (3, np.zeros((1, 1), np.float32), "object_index: dimension 0 must be 23"),
        (3, np.zeros((23, 37), np.int32), "object_index: expected dtype float32"),
        (3, np.zeros((23 * 37,), np.float32), "object_index: expected 2 dimensions"),
        (3, np.zeros((37, 23), np.float32).T, "object_index: array must be C-contiguous"),
        (4, np.zeros((23, 37), np.int64), "object_id: expected dtype int32"),
        (5, np.zeros((37, 23), np.int32).T, "material_index: array must be C-contiguous"),
    ]
    for k, bad, msg in cases:
        p = list(good)
        p[k] = bad
        with pytest.raises(ValueError, match=msg):
            call(tuple(p))
    for k, name in enumerate(["combined", "depth", "normal", "object_index", "object_id", "material_index"]):
        ro = list(good)
        ro[k] = good[k].copy()
        ro[k].flags.writeable = False
        with pytest.raises(ValueError, match=f"{name}: the pass array is read-only"):
            call(tuple(ro))
    O = len(scene.object_pass_index)
    with pytest.raises(ValueError, match=f"pass_index: dimension 0 must be {O}"):
        call(good, np.zeros(O - 1, np.int32))           # one per object, or a write past it
    with pytest.raises(ValueError, match="pass_index: expected integers"):
        call(good, np.zeros(O, np.float32))
    with pytest.raises(ValueError, match="pass_index: values outside the int32 range"):
        call(good, np.full(O, 2**40, np.int64))
    call(good, np.arange(O, dtype=np.int64))              # a hand-built scene's int64 indices work


def _compare(a, b, bh):
    for p in PASSES:
        x, y = getattr(a, p), getattr(b, p)
        if p == "combined" and bh:
            np.testing.assert_allclose(x, y, rtol=BH_RTOL, atol=0, err_msg=p)
        else:
            assert np.array_equal(x, y), p
    assert a.stats.counts == b.stats.counts


@pytest.mark.parametrize("camera", ["perspective", "perspective_shifted", "orthographic"])
@pytest.mark.parametrize("n", [1, 4, 5, 16])
@pytest.mark.parametrize("pixel_filter", ["box", "blackman_harris"])
@pytest.mark.parametrize("transparent", [False, True])
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_render_tile_path_matches_numpy_path(camera, n, pixel_filter, transparent, precision, spy):
    scene, cams = cameras()
    s = rc.RenderSettings(samples=n, pixel_filter=pixel_filter, transparent_film=transparent, tile_size=10,
                          seed=9, precision=precision)
    new = rc.render(scene, cams[camera], s)
    assert len(spy) == 12                    # 4 x 3 tiles of 10 px (the last ones 7 and 3 wide)
    old = rc.render(scene, cams[camera], s, _cpp_film=False)
    assert len(spy) == 12
    _compare(new, old, pixel_filter == "blackman_harris")
    # The C++ stage timers really ran (the keys themselves are pre-filled with 0 by render()).
    assert new.stats.times["camera_rays"] > 0 and new.stats.times["trace_shade"] > 0
    if n > 1:
        assert new.stats.times["reconstruct"] > 0
    if transparent:
        assert 0 < np.mean(new.combined[..., 3]) < 1      # the sky shows: alpha 0 there


@pytest.mark.parametrize("tile_size,width", [(7, 3.1), (64, 1.5), (1, 2.2)])
def test_odd_tiles_and_wide_filters_at_the_border(tile_size, width, spy):
    scene, cams = cameras(19, 11)
    s = rc.RenderSettings(samples=5, pixel_filter="blackman_harris", filter_width=width, tile_size=tile_size)
    new = rc.render(scene, cams["orthographic"], s)
    assert len(spy) == math.ceil(19 / tile_size) * math.ceil(11 / tile_size)
    _compare(new, rc.render(scene, cams["orthographic"], s, _cpp_film=False), True)


def test_float64_two_level_and_far_scene(spy):
    scene, cam = demo_scenes.whitted_scene(21, 15, offset=(1e5, 1e5, 0.0))    # rendered rebased
    s = rc.RenderSettings(samples=4, precision="float64", tile_size=8)
    new = rc.render(scene, cam, s, reuse=True)
    assert spy and new.stats.render_offset != (0.0, 0.0, 0.0)
    _compare(new, rc.render(scene, cam, s, reuse=True, _cpp_film=False), False)


def test_thread_count_and_packets_do_not_change_the_tile():
    scene, cam = demo_scenes.whitted_scene(30, 20)
    s = rc.RenderSettings(samples=4, pixel_filter="blackman_harris")
    plan = rc.plan_effects(scene, s)
    t = CppTracer(scene, s)
    t.threads = 1
    a = t.render_tile(camera_frame(cam), (0, 0, 30, 20), plan, s)
    t.threads, t.packets = 2, False
    b = t.render_tile(camera_frame(cam), (0, 0, 30, 20), plan, s)
    for x, y in zip(a[:7], b[:7]):
        assert np.array_equal(x, y)
    assert a.counts == b.counts


@pytest.mark.parametrize("camera", ["perspective_shifted", "orthographic"])
def test_render_tile_depth_is_camera_depth(camera):
    """The depth pass computed in C++ (camera_rays.h depth_along) is camera.depth of the hit
    positions, bit for bit in float64 (the float32 pass compared by _compare hides last-bit
    differences), and 0 where the centre ray misses."""
    scene, cams = cameras()
    cam = cams[camera]                      # not axis-aligned: every product of the sum matters
    s = rc.RenderSettings(samples=1)
    tr = CppTracer(scene, s).render_tile(camera_frame(cam), (0, 0, 37, 23), rc.plan_effects(scene, s), s)
    assert 0 < tr.hit.sum() < tr.hit.size
    assert np.array_equal(tr.depth[tr.hit], cam.depth(tr.position[tr.hit]))
    assert np.all(tr.depth[~tr.hit] == 0)


def _mesh_and_lights_scene():
    """A diffuse mesh ball, a mirror wall of triangles and a glass sphere under four single-sample
    lights (point, spot, sun, 1 x 1 area): the rays render_tile gathers into packets."""
    g = np.linspace(-3.0, 3.0, 13)
    gx, gz = np.meshgrid(g, g)
    wall = np.stack([gx.ravel(), 2.5 + 0.2 * gx.ravel(), gz.ravel()], 1)
    q = (np.arange(12)[:, None] * 13 + np.arange(12)[None, :]).ravel()
    th, ph = np.meshgrid(np.linspace(0.1, np.pi - 0.1, 12), np.linspace(0, 2 * np.pi, 24, endpoint=False),
                         indexing="ij")
    ball = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1).reshape(-1, 3) * 0.8
    i, j = np.meshgrid(np.arange(11), np.arange(24), indexing="ij")
    a, b = (i * 24 + j).ravel(), (i * 24 + (j + 1) % 24).ravel()
    b_ = rc.SceneBuilder()
    b_.add_material(rc.Material())
    mirror = b_.add_material(rc.Material("mirror", "conductor", (0.9, 0.9, 0.9)))
    glass = b_.add_material(rc.Material("glass", "dielectric", (1.0, 1.0, 1.0), ior=1.5))
    b_.add_object("ball")
    ball_faces = np.concatenate([np.stack([a, a + 24, b], 1), np.stack([b, a + 24, b + 24], 1)])
    b_.add_mesh(ball + (-0.6, 0.4, 0.8), ball_faces)
    b_.add_object("wall")
    b_.add_mesh(wall, np.concatenate([np.stack([q, q + 1, q + 14], 1), np.stack([q, q + 14, q + 13], 1)]),
                material=mirror, object_id=1)
    b_.add_sphere((1.0, -0.5, 0.7), 0.6, glass, b_.add_object("glass"))
    b_.add_light(rc.Light("point", position=(2.0, -2.0, 4.0), radiance=(30.0, 30.0, 30.0)))
    b_.add_light(rc.Light("spot", position=(-2.0, -2.0, 3.0), direction=(0.4, 0.4, -0.8), radiance=(20.0, 20.0, 20.0),
                          spot_cos_half=0.9, spot_blend=0.3))
    b_.add_light(rc.Light("sun", direction=(0.3, 0.2, -0.93), radiance=(1.0, 1.0, 1.0)))
    b_.add_light(rc.Light("area_rect", position=(0.0, -1.0, 4.0), direction=(0.0, 0.0, -1.0), u=(0.5, 0, 0),
                          v=(0, 0.5, 0), radiance=(10.0, 10.0, 10.0), samples=1))
    b_.set_world((0.05, 0.08, 0.12))
    return b_.build()


@pytest.mark.parametrize("samples", [1, 3])
def test_packets_of_shadow_and_mirror_rays_do_not_change_the_tile(samples):
    """render_tile with the rays of camera hits in packets (camera_shading.h: shadow rays towards
    four single-sample lights, mirror rays off a triangle wall) against ray by ray, on tiles whose
    sides are not multiples of the 4-pixel block (cut blocks, sample chunks after an odd pixel
    count): every pass and count bit-identical, and packets really used for more than camera rays."""
    scene = _mesh_and_lights_scene()
    cam = rc.PerspectiveCamera(world_from_camera=demo_scenes.look_at((0.0, -6.0, 2.5), (0.0, 0.5, 0.8)), width=62,
                               height=38, lens=30.0)
    s = rc.RenderSettings(samples=samples, max_depth=3)
    plan = rc.plan_effects(scene, s)
    assert plan.shadows and plan.reflection and plan.refraction
    t = CppTracer(scene, s)
    for rect in ((0, 0, 62, 38), (3, 5, 40, 26)):
        t.threads, t.packets = 2, True
        a = t.render_tile(camera_frame(cam), rect, plan, s)
        n_packets = t.last_packet_rays
        t.threads, t.packets = 1, False
        b = t.render_tile(camera_frame(cam), rect, plan, s)
        for x, y in zip(a[:7], b[:7]):
            assert np.array_equal(x, y)
        assert a.counts == b.counts and a.counts["shadow"] > 0 and a.counts["reflection"] > 0
        if t.bvh_info()["node_width"] == 8:   # the packet path applies (AVX2)
            assert n_packets > a.counts["camera"]


def test_panoramic_camera_keeps_the_numpy_path(spy):
    scene, _ = demo_scenes.whitted_scene(8, 4)
    cam = rc.PanoramicCamera(width=24, height=12, world_from_camera=demo_scenes.look_at((0, -7, 3.2), (0, 0, 0.8)))
    s = rc.RenderSettings(samples=4, tile_size=16)
    new = rc.render(scene, cam, s)
    assert not spy and np.any(new.object_id >= 0)
    _compare(new, rc.render(scene, cam, s, _cpp_film=False), False)


def test_cancel_stays_per_tile(spy):
    scene, cam = demo_scenes.whitted_scene(32, 32)
    seen = []
    r = rc.render(scene, cam, rc.RenderSettings(samples=4, tile_size=16), on_tile=lambda *a: seen.append(a),
                  should_cancel=lambda: len(seen) >= 1)
    assert r.cancelled and len(spy) == 1 and np.all(r.combined[16:] == 0) and np.any(r.combined[:16, :16] != 0)


# --- bad input -------------------------------------------------------------------------------------
def _frame(**changes):
    f = camera_frame(demo_scenes.whitted_scene(8, 6)[1])
    f.update(changes)
    return {k: v for k, v in f.items() if v is not None}


@pytest.mark.parametrize("frame,match", [
    (_frame(e=None), "camera 'e' is missing"),
    (_frame(c=np.zeros(3, np.float32)), "camera 'c': expected dtype float64"),
    (_frame(a=np.zeros((3, 1))), "camera 'a': expected 1 dimensions"),
    (_frame(b=np.array([0.0, np.nan, 0.0])), "camera 'b' contains NaN"),
    (_frame(kind=2), "'kind' must be 0"),
    (_frame(width=0), "'width' and 'height' must be integers"),
    (_frame(height=2.5), "'width' and 'height' must be integers"),
    (_frame(clip_start=5.0, clip_end=1.0), "clip range"),
    (_frame(clip_end=math.inf), "'clip_end' must be finite"),
    (_frame(width="8"), "'width' must be a number"),
    (_frame(forward=-camera_frame(demo_scenes.whitted_scene(8, 6)[1])["forward"]), "in front of the eye"),
    (_frame(depth_origin=None), "camera 'depth_origin' is missing"),
    (_frame(depth_axis=np.array([0.0, 0.0, np.inf])), "camera 'depth_axis' contains"),
])
def test_bad_camera_frames_are_refused(frame, match):
    with pytest.raises(ValueError, match=match):
        _core.camera_rays(frame, np.zeros(2), np.zeros(2))


def test_bad_orthographic_frame_and_positions_are_refused():
    f = camera_frame(rc.OrthographicCamera(width=4, height=4))
    with pytest.raises(ValueError, match="'ex' and 'ey' must be > 0"):
        _core.camera_rays(dict(f, ex=0.0), np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="'direction' must be a unit vector"):
        _core.camera_rays(dict(f, direction=np.array([0.0, 0.0, -2.0])), np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="px contains NaN"):
        _core.camera_rays(f, np.array([np.nan]), np.zeros(1))
    with pytest.raises(ValueError, match="py: dimension 0 must be 2"):
        _core.camera_rays(f, np.zeros(2), np.zeros(3))


def test_bad_tiles_samples_and_filters_are_refused():
    scene, cam = demo_scenes.whitted_scene(8, 6)
    s = rc.RenderSettings(samples=4)
    t, plan, f = CppTracer(scene, s), rc.plan_effects(scene, s), camera_frame(cam)
    sl = np.ones(len(scene.lights), bool)

    def call(rect=(0, 0, 8, 6), n=4, kind=0, width=1.5, lights=sl, depth=8):
        return t._core.render_tile(f, *rect, n, 0, kind, width, False, True, lights, True, True, depth)
    assert call()[0].shape == (6, 8, 4)
    for kw, match in [({"rect": (0, 0, 9, 6)}, "inside the 8x6 image"), ({"rect": (3, 0, 3, 6)}, "non-empty"),
                      ({"rect": (-1, 0, 4, 6)}, "non-empty rectangle"), ({"n": 0}, r"samples must be in \[1, 65536\]"),
                      ({"n": 70000}, "samples must be"), ({"kind": 2}, "filter_kind must be 0"),
                      ({"kind": 1, "width": math.nan}, "filter_width must be finite"),
                      ({"kind": 1, "width": 0.0}, "filter_width"), ({"kind": 1, "width": 64.5}, r"\(0, 64\]"),
                      ({"lights": np.ones(3, bool)}, "shadow_lights: dimension 0"),
                      ({"lights": np.ones(len(scene.lights))}, "shadow_lights: expected dtype bool"),
                      ({"depth": 65}, "max_depth must be in")]:
        with pytest.raises(ValueError, match=match):
            call(**kw)
    # The box filter does not use its width (sampling.py): any width is taken, as on the NumPy path.
    assert call(kind=0, width=math.nan)[0].shape == (6, 8, 4)
    with pytest.raises(ValueError, match="must be a non-empty rectangle"):
        _core.pixel_samples(0, 0, 0, 4, 4, 0)
    # Image sizes whose sample count would wrap the int64 products: refused before any allocation
    # (these once reached the splat loops with empty buffers).
    with pytest.raises(ValueError, match=r"width and height must be in \[1, 2\^30\]"):
        _core.splat(np.zeros(0), np.zeros(0), np.zeros((0, 4)), 0, 0, 2**31, 2**31, 2**31, 2**31, 4, 0, 1.0)
    with pytest.raises(ValueError, match="more than 2\\^32 samples"):
        _core.splat(np.zeros(0), np.zeros(0), np.zeros((0, 4)), 0, 0, 2**30, 2**30, 2**30, 2**30, 4, 0, 1.0)
    px, py, _, _ = pixel_samples(0, 0, 8, 6, 4, 0)
    with pytest.raises(ValueError, match="extended tile"):
        _core.splat(px[:-1], py[:-1], np.zeros((len(px) - 1, 4)), 0, 0, 8, 6, 8, 6, 4, 0, 1.5)
    with pytest.raises(ValueError, match="values: dimension 1 must be 4"):
        _core.splat(px, py, np.zeros((len(px), 3)), 0, 0, 8, 6, 8, 6, 4, 0, 1.5)
    with pytest.raises(ValueError, match="py contains NaN"):
        _core.splat(px, np.full(len(px), np.nan), np.zeros((len(px), 4)), 0, 0, 8, 6, 8, 6, 4, 0, 1.5)


@pytest.mark.parametrize("pixel_filter,width,cpp", [("box", 100.0, True), ("blackman_harris", 64.0, True),
                                                   ("blackman_harris", 80.0, False)])
def test_filter_widths_choose_the_path_and_render_alike(pixel_filter, width, cpp, spy):
    """Any box width and Blackman-Harris up to _core.MAX_FILTER_WIDTH take the C++ tile path;
    wider Blackman-Harris filters (Blender allows far wider ones) render on the NumPy path. Either
    way the picture is the NumPy path's."""
    assert _core.MAX_FILTER_WIDTH == 64.0
    scene, cam = demo_scenes.whitted_scene(12, 8)
    s = rc.RenderSettings(samples=4, pixel_filter=pixel_filter, filter_width=width, tile_size=8)
    new = rc.render(scene, cam, s)
    assert bool(spy) == cpp
    _compare(new, rc.render(scene, cam, s, _cpp_film=False), pixel_filter == "blackman_harris")


def test_seeds_outside_uint64_and_fractional_depths_are_refused():
    """Both tile paths hash the seed as a uint64, so settings refuse any other seed (the C++ path
    once wrapped it modulo 2^64 where NumPy raised); render_tile refuses a max_depth it would
    have truncated, as shade does."""
    for bad in (-1, 2**64, 1.5, True):
        with pytest.raises(ValueError, match="seed must be an integer"):
            rc.RenderSettings(seed=bad)
    assert rc.RenderSettings(seed=2**64 - 1).seed == 2**64 - 1
    scene, cam = demo_scenes.whitted_scene(8, 6)
    s = rc.RenderSettings(samples=4)
    t, plan = CppTracer(scene, s), rc.plan_effects(scene, s)
    import dataclasses
    for depth in (2.5, True):
        with pytest.raises(ValueError, match="max_depth must be an integer"):
            t.render_tile(camera_frame(cam), (0, 0, 8, 6), dataclasses.replace(plan, max_depth=depth), s)
