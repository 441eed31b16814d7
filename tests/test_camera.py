"""Cameras (raycast_core/camera.py) against hand-computed cases and the Blender formulas of
shared/docs/blender-conversions.md: sensor fits, portrait/landscape, shift, pixel aspect,
orthographic, clipping, panoramic (equirectangular, fisheye) directions, validation."""
import math

import numpy as np
import pytest

import raycast_core as rc
from raycast_core.camera import CameraError


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def blender_dir(i, j, W, H, ex, ey, s, shift_x=0.0, shift_y=0.0):
    """The doc's camera-space ray: (shift_x s + ((i+½)/W − ½) ex, shift_y s + (½ − (j+½)/H) ey, −1)."""
    return unit(np.stack([shift_x * s + ((i + 0.5) / W - 0.5) * ex,
                          shift_y * s + (0.5 - (j + 0.5) / H) * ey, -np.ones_like(i * 1.0)], -1))


def all_pixels(cam):
    r = cam.generate_rays(*cam.pixel_centers())
    jj, ii = np.mgrid[0:cam.height, 0:cam.width]
    return r, ii.ravel(), jj.ravel()


def test_hand_computed_landscape_corner_pixel():
    # lens 50, sensor 36 → s = 0.72; 4x2 landscape, AUTO = horizontal: ex = 0.72, ey = 0.36.
    cam = rc.PerspectiveCamera(width=4, height=2)
    r = cam.generate_rays([0.5], [0.5])                    # pixel (0, 0), top-left
    np.testing.assert_allclose(r.directions[0], unit([-0.375 * 0.72, 0.25 * 0.36, -1]), rtol=1e-14)
    np.testing.assert_array_equal(r.origins[0], [0, 0, 0])
    assert cam.extents() == pytest.approx((0.72, 0.36))


@pytest.mark.parametrize("fit, W, H, size, ex_ey", [
    ("AUTO", 4, 2, 36, lambda s, a: (s, s / a)),           # landscape: horizontal
    ("AUTO", 2, 4, 36, lambda s, a: (s * a, s)),           # portrait: sensor_width on the long (vertical) axis
    ("HORIZONTAL", 2, 4, 36, lambda s, a: (s, s / a)),
    ("VERTICAL", 4, 2, 24, lambda s, a: (s * a, s)),       # sensor_height
    ("VERTICAL", 2, 4, 24, lambda s, a: (s * a, s)),
])
def test_sensor_fits_match_the_doc(fit, W, H, size, ex_ey):
    cam = rc.PerspectiveCamera(width=W, height=H, sensor_fit=fit, lens=50, sensor_width=36,
                               sensor_height=24, shift_x=0.1, shift_y=-0.2)
    s = size / 50
    ex, ey = ex_ey(s, W / H)
    assert cam.extents() == pytest.approx((ex, ey), rel=1e-14)
    r, i, j = all_pixels(cam)
    np.testing.assert_allclose(r.directions, blender_dir(i, j, W, H, ex, ey, s, 0.1, -0.2),
                               rtol=1e-13, atol=1e-15)


def test_random_cameras_match_the_blender_formula_and_rotate_with_matrix_world():
    rng = np.random.default_rng(11)
    for _ in range(20):
        W, H = (int(x) for x in rng.integers(1, 9, 2))
        pax, pay = rng.uniform(0.5, 2, 2)
        fit = str(rng.choice(["AUTO", "HORIZONTAL", "VERTICAL"]))
        lens, sw, sh = rng.uniform(10, 100), rng.uniform(10, 40), rng.uniform(10, 40)
        sx, sy = rng.uniform(-0.5, 0.5, 2)
        q, rr = np.linalg.qr(rng.normal(size=(3, 3)))
        R = q * np.sign(np.diag(rr))
        M = np.eye(4)
        M[:3, :3] = R * rng.uniform(0.5, 3)                # uniform scale: removed by the camera
        M[:3, 3] = rng.normal(size=3)
        cam = rc.PerspectiveCamera(world_from_camera=M, width=W, height=H, pixel_aspect=(pax, pay),
                                   sensor_fit=fit, lens=lens, sensor_width=sw, sensor_height=sh,
                                   shift_x=sx, shift_y=sy)
        horizontal = fit == "HORIZONTAL" or (fit == "AUTO" and W * pax >= H * pay)
        s = (sh if fit == "VERTICAL" else sw) / lens
        a = (W * pax) / (H * pay)
        ex, ey = (s, s / a) if horizontal else (s * a, s)
        r, i, j = all_pixels(cam)
        expected = blender_dir(i, j, W, H, ex, ey, s, sx, sy) @ R.T
        np.testing.assert_allclose(r.directions, expected, atol=1e-12)
        np.testing.assert_allclose(r.origins, np.broadcast_to(M[:3, 3], r.origins.shape), atol=1e-15)


def test_clip_is_planar():
    cam = rc.PerspectiveCamera(width=5, height=3, clip_start=0.5, clip_end=20.0)
    r, _, _ = all_pixels(cam)
    cos = r.directions @ cam.forward
    np.testing.assert_allclose(r.tmin * cos, 0.5, rtol=1e-14)
    np.testing.assert_allclose(r.tmax * cos, 20.0, rtol=1e-14)
    # depth() is the distance along the view axis (Blender Z).
    p = r.origins + r.directions * r.tmax[:, None]
    np.testing.assert_allclose(cam.depth(p), 20.0, rtol=1e-13)


def test_orthographic_hand_computed():
    cam = rc.OrthographicCamera(width=4, height=2, ortho_scale=6.0, clip_start=0.1, clip_end=50.0)
    assert cam.extents() == (6.0, 3.0)
    r = cam.generate_rays([0.5, 3.5], [0.5, 1.5])
    np.testing.assert_allclose(r.origins, [[-2.25, 0.75, 0], [2.25, -0.75, 0]])
    np.testing.assert_array_equal(r.directions, [[0, 0, -1], [0, 0, -1]])
    assert r.tmin.tolist() == [0.1, 0.1] and r.tmax.tolist() == [50.0, 50.0]


def test_orthographic_portrait_shift_and_rotation():
    M = np.eye(4)
    M[:3, :3] = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]        # camera -Z looks along world -X
    M[:3, 3] = [10, 0, 0]
    cam = rc.OrthographicCamera(world_from_camera=M, width=2, height=4, ortho_scale=4.0,
                                shift_x=0.25)
    assert cam.extents() == (2.0, 4.0)                     # AUTO portrait: scale on the vertical
    r = cam.generate_rays([1.0], [2.0])                     # image centre
    # Shift: 0.25·4 along camera +X = world −Z.
    np.testing.assert_allclose(r.origins[0], [10, 0, -1.0], atol=1e-15)
    np.testing.assert_allclose(r.directions[0], [-1, 0, 0], atol=1e-15)


def test_equirectangular_directions():
    cam = rc.PanoramicCamera(width=4, height=2)
    r = cam.generate_rays([2.5, 0.5], [0.5, 1.5])
    # (2.5/4 → lon = π/4, 1 − 0.5/2 → lat = π/4); (0.5/4 → lon = −3π/4, lat = −π/4).
    c = math.sqrt(0.5)
    np.testing.assert_allclose(r.directions[0], [c * c, c, -c * c], atol=1e-15)
    np.testing.assert_allclose(r.directions[1], [c * -c, -c, -c * -c], atol=1e-15)
    # Image centre looks down the camera's −Z, the right edge is +X at lon = π/2.
    r = cam.generate_rays([2.0, 3.0], [1.0, 1.0])
    np.testing.assert_allclose(r.directions, [[0, 0, -1], [1, 0, 0]], atol=1e-15)
    p = np.array([[3.0, 4.0, 0.0]])
    assert cam.depth(p)[0] == 5.0                          # panoramic depth: distance


def test_fisheye_centre_and_outside_circle():
    cam = rc.PanoramicCamera(panorama_type="FISHEYE_EQUISOLID", width=30, height=20,
                             fisheye_lens=5.0, fisheye_fov=math.pi, sensor_width=36)
    r = cam.generate_rays([15.0, 0.5], [10.0, 0.5])
    np.testing.assert_allclose(r.directions[0], [0, 0, -1], atol=1e-15)
    assert r.tmax[0] > 0 and r.tmax[1] == -np.inf          # corner: outside the image circle
    # Equisolid: r = 2 f sin(θ/2). A point at sensor radius 5 mm (x only): θ = 2 asin(0.5) = 60°.
    x_px = 15 + 5.0 / 36 * 30
    d = cam.generate_rays([x_px], [10.0]).directions[0]
    assert math.degrees(math.acos(-d[2])) == pytest.approx(60.0, rel=1e-12)


@pytest.mark.parametrize("kwargs, match", [
    (dict(width=0), "resolution"),
    (dict(width=2.5), "integers"),
    (dict(clip_start=5.0, clip_end=1.0), "clip range"),
    (dict(clip_start=-1.0), "clip range"),
    (dict(lens=0.0), "lens"),
    (dict(sensor_fit="DIAGONAL"), "sensor_fit"),
    (dict(pixel_aspect=(0.0, 1.0)), "pixel aspect"),
    (dict(world_from_camera=np.full((4, 4), np.nan)), "NaN"),
    (dict(world_from_camera=np.eye(3)), "4x4"),
    (dict(world_from_camera=np.diag([1.0, 0.0, 1.0, 1.0])), "zero scale"),
    (dict(shift_x=np.inf), "shift"),
])
def test_perspective_validation(kwargs, match):
    with pytest.raises(CameraError, match=match):
        rc.PerspectiveCamera(**kwargs)


def test_other_camera_validation():
    with pytest.raises(CameraError, match="ortho_scale"):
        rc.OrthographicCamera(ortho_scale=-1.0)
    with pytest.raises(CameraError, match="panorama type"):
        rc.PanoramicCamera(panorama_type="MIRRORBALL")
    with pytest.raises(CameraError, match="ranges"):
        rc.PanoramicCamera(latitude_min=1.0, latitude_max=0.0)
    with pytest.raises(CameraError, match="same length"):
        rc.PerspectiveCamera().generate_rays([0.5, 1.5], [0.5])


def test_integer_clip_values_give_float_ray_bounds():
    # Exporters and users may pass ints (clip_end=100); the ray bounds must still be float64.
    import raycast_core as rc
    for cam in (rc.OrthographicCamera(width=4, height=3, clip_start=0, clip_end=100),
                rc.PerspectiveCamera(width=4, height=3, clip_start=1, clip_end=100),
                rc.PanoramicCamera(width=4, height=3, clip_start=0, clip_end=100)):
        rays = cam.generate_rays(*cam.pixel_centers())
        assert rays.tmin.dtype == np.float64 and rays.tmax.dtype == np.float64


def test_non_finite_shift_is_refused_for_perspective_and_orthographic():
    import raycast_core as rc
    for cls in (rc.PerspectiveCamera, rc.OrthographicCamera):
        with pytest.raises(rc.CameraError, match="shift must be finite"):
            cls(width=4, height=3, shift_x=float("nan"))


def test_world_from_camera_is_frozen_with_its_frame():
    """The matrix is kept read-only with its cached decomposition (camera._frame): an in-place
    write is refused, and pickle / copy / dataclasses.replace give cameras whose matrix is frozen
    again and whose position and depth follow it."""
    import copy
    import dataclasses
    import pickle
    m = np.eye(4)
    m[:3, 3] = (1.0, 2.0, 3.0)
    cam = rc.PerspectiveCamera(world_from_camera=m, width=8, height=6)
    m[:3, 3] = 9.0                            # the caller's array is copied, not kept
    assert np.array_equal(cam.position, [1, 2, 3])
    with pytest.raises(ValueError):
        cam.world_from_camera[0, 3] = 5.0
    p = np.array([[1.0, 2.0, 0.0]])
    for c in (pickle.loads(pickle.dumps(cam)), copy.deepcopy(cam), copy.copy(cam), dataclasses.replace(cam)):
        assert not c.world_from_camera.flags.writeable
        assert np.array_equal(c.position, [1, 2, 3]) and np.array_equal(c.depth(p), cam.depth(p))
    assert cam == dataclasses.replace(cam)
