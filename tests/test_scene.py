"""SceneBuilder validation and flattening (raycast_core/scene.py): shapes, dtypes, NaN, ranges,
zero-area triangles, id order, normalisation."""
import numpy as np
import pytest

import raycast_core as rc
from raycast_core.scene import SceneError

TRI = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])


def builder(**kw):
    b = rc.SceneBuilder(**kw)
    b.add_material(rc.Material("m"))
    b.add_object("o")
    return b


@pytest.mark.parametrize("verts, faces, match", [
    (np.zeros((3, 2)), [[0, 1, 2]], r"vertices must have shape \(V, 3\)"),
    (TRI, [[0, 1]], r"triangles must have shape \(T, 3\)"),
    (TRI.astype(int), [[0, 1, 2]], "vertices must be floating point"),
    (TRI, np.array([[0, 1, 2]], float), "triangles must be integers"),
    (np.where([[1, 0, 0], [0, 0, 0], [0, 0, 0]], np.nan, TRI), [[0, 1, 2]], "NaN or Inf"),
    (TRI, [[0, 1, 3]], "triangle index out of range"),
    (TRI, [[0, 1, -1]], "triangle index out of range"),
])
def test_mesh_validation(verts, faces, match):
    with pytest.raises(SceneError, match=match):
        builder().add_mesh(verts, faces)


def test_mesh_material_object_and_corner_normal_checks():
    b = builder()
    with pytest.raises(SceneError, match="material index out of range"):
        b.add_mesh(TRI, [[0, 1, 2]], material=1)
    with pytest.raises(SceneError, match="object index 2 out of range"):
        b.add_mesh(TRI, [[0, 1, 2]], object_id=2)
    with pytest.raises(SceneError, match=r"corner_normals must have shape \(1, 3, 3\)"):
        b.add_mesh(TRI, [[0, 1, 2]], corner_normals=np.zeros((1, 3)))
    with pytest.raises(SceneError, match="corner normals contain NaN"):
        b.add_mesh(TRI, [[0, 1, 2]], corner_normals=np.full((1, 3, 3), np.nan))


def test_zero_area_triangles_dropped_or_error():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0.0]])
    F = [[0, 1, 2], [0, 1, 3], [1, 1, 2]]             # collinear, repeated index
    b = builder()
    b.add_mesh(V, F)
    s = b.build()
    assert s.num_triangles == 1 and s.triangles.tolist() == [[0, 1, 2]]
    assert any("dropped 2 zero-area" in w for w in s.warnings)
    with pytest.raises(SceneError, match="2 zero-area triangles"):
        builder(degenerate="error").add_mesh(V, F)
    with pytest.raises(SceneError, match="degenerate"):
        rc.SceneBuilder(degenerate="keep")


def test_corner_normals_normalised_and_zero_falls_back_to_geometric():
    cn = np.array([[[0, 0, 2.0], [0, 0, 0], [3, 0, 4]]])
    b = builder()
    b.add_mesh(TRI, [[0, 1, 2]], corner_normals=cn)
    s = b.build()
    np.testing.assert_allclose(s.corner_normals[0], [[0, 0, 1], [0, 0, 1], [0.6, 0, 0.8]], rtol=1e-7)
    assert s.corner_normals.dtype == np.float32


@pytest.mark.parametrize("call, match", [
    (lambda b: b.add_sphere((0, 0, 0), -1.0), "radius must be finite and > 0"),
    (lambda b: b.add_sphere((0, 0, 0), 0.0), "radius must be finite and > 0"),
    (lambda b: b.add_sphere((0, 0, 0), np.nan), "radius"),
    (lambda b: b.add_sphere((0, np.nan, 0), 1.0), "center: contains NaN"),
    (lambda b: b.add_sphere((0, 0), 1.0), "expected 3 components"),
    (lambda b: b.add_plane((0, 0, 0), (0, 0, 0)), "normal must be non-zero"),
    (lambda b: b.add_plane((0, 0, np.inf), (0, 0, 1)), "NaN or Inf"),
    (lambda b: b.add_material(rc.Material("x", kind="plastic")), "unknown kind"),
    (lambda b: b.add_material(rc.Material("x", color=(1, -1, 0))), "color must be >= 0"),
    (lambda b: b.add_material(rc.Material("x", ior=0.0)), "ior must be finite and > 0"),
    (lambda b: b.add_material(rc.Material("x", phong_exponent=-1)), "phong_exponent"),
    (lambda b: b.add_object("x", visibility=256), "visibility must be a bit mask"),
    (lambda b: b.add_light(rc.Light("laser")), "unknown kind"),
    (lambda b: b.add_light(rc.Light("point", radiance=(-1, 0, 0))), "radiance must be >= 0"),
    (lambda b: b.add_light(rc.Light("sun", direction=(0, 0, 0))), "direction must be non-zero"),
    (lambda b: b.add_light(rc.Light("area_rect", u=(1, 0, 0), v=(2, 0, 0))), "zero area"),
    (lambda b: b.add_light(rc.Light("area_disk", samples=0)), "samples must be >= 1"),
    (lambda b: b.add_light(rc.Light("spot", spot_blend=1.5)), "spot_blend"),
    (lambda b: b.set_world((0, -1, 0)), "world color must be >= 0"),
])
def test_validation_errors(call, match):
    with pytest.raises(SceneError, match=match):
        call(builder())


def test_ids_order_and_arrays():
    b = rc.SceneBuilder()
    m0 = b.add_material(rc.Material("a"))
    m1 = b.add_material(rc.Material("b", kind="glass"))
    assert b.add_material(rc.Material("a", color=(1, 0, 0))) == m0     # names are unique
    o0, o1 = b.add_object("x", pass_index=5), b.add_object("y")
    b.add_plane((0, 0, 0), (0, 0, 3), material=m1, object_id=o1)
    b.add_sphere((1, 2, 3), 0.5, material=m0, object_id=o0)
    b.add_mesh(TRI, [[0, 1, 2]], material=[m1], object_id=o1)
    b.add_mesh(TRI + 5, [[2, 1, 0]], material=m0, object_id=o0)
    s = b.build()
    assert (s.num_triangles, s.num_spheres, s.num_planes, s.num_primitives) == (2, 1, 1, 4)
    assert s.triangles.tolist() == [[0, 1, 2], [5, 4, 3]]               # index offsets per mesh
    assert s.prim_material().tolist() == [m1, m0, m0, m1]               # [tris | spheres | planes]
    assert s.prim_object().tolist() == [o1, o0, o0, o1]
    np.testing.assert_array_equal(s.plane_normal[0], [0, 0, 1])
    assert s.object_pass_index.tolist() == [5, 0] and s.materials.kind.tolist() == [0, 2]
    assert s.positions.dtype == np.float64 and s.triangles.dtype == np.int32
    lo, hi = s.bounds()
    np.testing.assert_array_equal(lo, [0, 0, 0])
    np.testing.assert_array_equal(hi, [6, 6, 5])


def test_empty_build_gets_a_default_material_and_object():
    s = rc.SceneBuilder().build()
    assert len(s.materials) == 1 and s.object_names == ("default",) and s.num_primitives == 0
    assert s.lights.radiance.shape == (0, 3)


def test_light_direction_normalised():
    b = rc.SceneBuilder()
    b.add_light(rc.Light("sun", direction=(0, 0, -5)))
    np.testing.assert_array_equal(b.build().lights.direction[0], [0, 0, -1])
