"""Scan conversion: signs, distances and volumes against closed-form values."""

import numpy as np
import pytest

import snowbuild
from conftest import box, plane, polyhedron_volume, uv_sphere


def test_sphere_is_a_level_set_named_solid(sphere_level_set):
    assert sphere_level_set.name == "solid"
    assert sphere_level_set.voxel_size == pytest.approx(0.02)
    assert sphere_level_set.half_width == pytest.approx(3.0)


def test_sphere_signs(sphere_level_set):
    inside = sphere_level_set.sample([[0.95, 0, 0], [0, 0.97, 0], [0, 0, -0.96]])
    outside = sphere_level_set.sample([[1.05, 0, 0], [0, -1.03, 0], [0, 0, 1.04]])
    assert (inside < 0).all() and (outside > 0).all()


def test_sphere_distances_match_analytic(sphere_level_set):
    rng = np.random.default_rng(1)
    directions = rng.normal(size=(2000, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    offsets = rng.uniform(-0.03, 0.03, size=(2000, 1))  # 1.5 voxels: trilinear stencil inside the band
    points = directions * (1.0 + offsets)
    error = sphere_level_set.sample(points) - offsets[:, 0]
    # Trilinear interpolation of a distance field plus the mesh's faceting: a tenth of a voxel.
    assert np.abs(error).max() < 0.1 * 0.02


def test_sphere_volume_within_one_percent(sphere_level_set):
    analytic = 4.0 / 3.0 * np.pi
    assert sphere_level_set.volume() == pytest.approx(analytic, rel=0.01)
    v, t, q = uv_sphere()
    tris = np.vstack([t, q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    assert sphere_level_set.volume() == pytest.approx(polyhedron_volume(v, tris), rel=0.005)


def test_sphere_area_within_one_percent(sphere_level_set):
    assert sphere_level_set.area() == pytest.approx(4.0 * np.pi, rel=0.01)


def test_box_with_transform_applied_by_caller():
    # World-space vertices: the caller applies the object matrix (rotation about z by 30 degrees).
    v, q = box((-0.5, -0.5, -0.5), (0.5, 0.5, 0.5))
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    world = v @ rot.T + [2.0, 1.0, 0.5]
    ls = snowbuild.scan_convert([snowbuild.Mesh("rotated", world, quads=q)], voxel_size=0.025)
    assert ls.volume() == pytest.approx(1.0, rel=0.01)
    face_centre = np.array([2.0, 1.0, 0.5]) + rot @ [0.5, 0, 0]
    normal = rot @ [1.0, 0, 0]
    d = ls.sample([face_centre + 0.04 * normal, face_centre - 0.04 * normal])
    assert d == pytest.approx([0.04, -0.04], abs=0.003)


def test_two_overlapping_boxes_union():
    a, qa = box((0, 0, 0), (1, 1, 1))
    b, qb = box((0.5, 0, 0), (1.5, 1, 1))
    ls = snowbuild.scan_convert([snowbuild.Mesh("a", a, quads=qa), snowbuild.Mesh("b", b, quads=qb)], 0.05)
    assert ls.volume() == pytest.approx(1.5, rel=0.01)


@pytest.mark.parametrize("flipped", [False, True])
def test_open_plane_is_solidified_below_its_surface(flipped):
    v, q = plane(size=2.0)
    mesh = snowbuild.Mesh("ground", v, quads=q[:, ::-1] if flipped else q)
    assert mesh.topology()["closed"] is False
    ls = snowbuild.scan_convert([mesh], voxel_size=0.05)
    # Snow rests on the plane itself: phi = z above it, and the solid is solidify_thickness voxels below.
    d = ls.sample([[0, 0, 0.0], [0, 0, 0.1], [0, 0, -0.1], [0, 0, -0.25]])
    assert d == pytest.approx([0.0, 0.1, -0.05, 0.1], abs=0.005)
    assert ls.volume() == pytest.approx(2.0 * 2.0 * 3 * 0.05, rel=0.01)


def test_open_plane_in_a_shell_is_a_slab_two_offsets_thick():
    v, q = plane(size=2.0)
    mesh = snowbuild.Mesh("ground", v, quads=q)
    ls = snowbuild.scan_convert([mesh], voxel_size=0.05, open_meshes=snowbuild.OpenMeshPolicy.CLOSE_SHELL,
                                shell_offset=1.0)
    # Thickness 2 * offset = 0.1: phi(0,0,z) = |z| - 0.05 near the middle of the plane.
    d = ls.sample([[0, 0, 0.0], [0, 0, 0.1], [0, 0, -0.1]])
    assert d == pytest.approx([-0.05, 0.05, 0.05], abs=0.005)
    # Steiner: the set within t of a square sheet of side a has volume 2t a^2 + (pi t^2 / 2) 4a + 4/3 pi t^3.
    t, a = 0.05, 2.0
    assert ls.volume() == pytest.approx(2 * t * a * a + np.pi * t * t / 2 * 4 * a + 4 / 3 * np.pi * t**3, rel=0.01)


def test_open_box_never_has_wrong_signs():
    v, q = box()
    mesh = snowbuild.Mesh("open_box", v, quads=q[:5])
    for policy in snowbuild.OpenMeshPolicy.SOLIDIFY, snowbuild.OpenMeshPolicy.CLOSE_SHELL:
        ls = snowbuild.scan_convert([mesh], voxel_size=0.05, open_meshes=policy)
        # A plain signed conversion reads the centre of a box missing its lid as inside: it is outside.
        assert ls.sample([[0.5, 0.5, 0.5]])[0] > 0
        assert ls.sample([[-0.025, 0.5, 0.5]])[0] < -0.02  # in the wall, whichever side it grew to


def test_open_mesh_refused_on_request():
    v, q = box()
    mesh = snowbuild.Mesh("lidless", v, quads=q[:5])
    with pytest.raises(ValueError, match=r"mesh 'lidless' is not closed \(4 boundary"):
        snowbuild.scan_convert([mesh], 0.05, open_meshes=snowbuild.OpenMeshPolicy.REFUSE)


def test_cancel_raises_cancelled(box_mesh):
    interrupter = snowbuild.Interrupter()
    interrupter.cancel()
    with pytest.raises(snowbuild.Cancelled):
        snowbuild.scan_convert([box_mesh], 0.05, interrupter=interrupter)


def test_dual_level_set_starts_without_snow(sphere_level_set):
    dual = snowbuild.DualLevelSet(sphere_level_set)
    assert dual.surface.name == "surface"
    assert dual.surface.active_voxel_count == dual.solid.active_voxel_count
    snow = dual.snow_layer()
    assert snow.name == "snow"
    assert snow.min_value() >= 0.0  # no voxel inside: the layer is empty
    assert snow.active_voxel_count == 0  # it follows the snow, not the objects' band
    verts, tris = snow.to_mesh()
    assert len(tris) == 0
    # The inputs stay intact.
    assert dual.surface.volume() == pytest.approx(sphere_level_set.volume())


def test_meshing_is_closed_outward_and_on_the_surface(sphere_level_set):
    verts, tris = sphere_level_set.to_mesh()
    assert verts.dtype == np.float32 and tris.dtype == np.int32
    assert polyhedron_volume(verts.astype(float), tris) == pytest.approx(4.0 / 3.0 * np.pi, rel=0.01)
    radii = np.linalg.norm(verts, axis=1)
    assert np.abs(radii - 1.0).max() < 0.02 * 0.5


def test_adaptive_meshing_uses_fewer_triangles(sphere_level_set):
    _, dense = sphere_level_set.to_mesh(adaptivity=0.0)
    verts, sparse = sphere_level_set.to_mesh(adaptivity=0.5)
    assert len(sparse) < 0.8 * len(dense)
    assert polyhedron_volume(verts.astype(float), sparse) == pytest.approx(4.0 / 3.0 * np.pi, rel=0.02)
