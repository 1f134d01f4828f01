"""Every bad input is a Python exception whose message names the object and the fix."""

import numpy as np
import pytest

import snowbuild
from conftest import box

V, Q = box()
T = np.array([[0, 1, 2]])


@pytest.mark.parametrize("vertices, message", [
    (np.zeros((4, 2)), r"mesh 'm': vertices must have shape \(N, 3\), got \(4, 2\)"),
    (np.zeros(12), r"vertices must have shape \(N, 3\), got \(12,\)"),
    (np.array([["a", "b", "c"]]), r"vertices must be a float array, got dtype <U1"),
])
def test_bad_vertex_arrays(vertices, message):
    with pytest.raises(ValueError, match=message):
        snowbuild.Mesh("m", vertices, T)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_coordinates(bad):
    v = V.copy()
    v[5, 2] = bad
    with pytest.raises(ValueError, match=r"mesh 'cube': vertex 5 has a NaN or infinite coordinate"):
        snowbuild.Mesh("cube", v, quads=Q)


def test_index_out_of_range():
    with pytest.raises(ValueError, match=r"mesh 'cube': quad 2 uses vertex 8 but the mesh has only 8"):
        q = Q.copy()
        q[2, 1] = 8
        snowbuild.Mesh("cube", V, quads=q)


def test_negative_index():
    with pytest.raises(ValueError, match=r"mesh 'cube': triangles: face 0 has index -1"):
        snowbuild.Mesh("cube", V, np.array([[0, -1, 2]]))


def test_float_indices_refused():
    with pytest.raises(ValueError, match=r"triangles must be an integer array, got dtype float64"):
        snowbuild.Mesh("cube", V, np.array([[0.0, 1.0, 2.0]]))


def test_triangles_of_wrong_shape():
    with pytest.raises(ValueError, match=r"triangles must have shape \(N, 3\), got \(1, 4\)"):
        snowbuild.Mesh("cube", V, np.array([[0, 1, 2, 3]]))


@pytest.mark.parametrize("vertices, faces", [(np.zeros((0, 3)), None), (V, None), (V, np.zeros((0, 3), int))])
def test_empty_meshes(vertices, faces):
    with pytest.raises(ValueError, match=r"mesh 'nothing' is empty"):
        snowbuild.Mesh("nothing", vertices, faces)


@pytest.mark.parametrize("voxel", [0.0, -0.1, float("nan"), float("inf")])
def test_voxel_size_must_be_positive(box_mesh, voxel):
    with pytest.raises(ValueError, match=r"voxel size must be a positive number of metres"):
        snowbuild.scan_convert([box_mesh], voxel)


def test_no_meshes():
    with pytest.raises(ValueError, match=r"no meshes to convert; select at least one mesh object"):
        snowbuild.scan_convert([], 0.1)


def test_memory_budget_states_estimate_and_limit(box_mesh):
    estimate = snowbuild.estimate_scan_bytes([box_mesh], 0.001)
    assert estimate > 2**30
    with pytest.raises(RuntimeError, match=r"would need about [0-9.]+ GiB, over the memory budget of "
                                           r"1\.00 GiB; use a larger voxel size or raise the budget"):
        snowbuild.scan_convert([box_mesh], 0.001, memory_budget=2**30)


def test_estimate_scales_with_resolution(box_mesh):
    coarse = snowbuild.estimate_scan_bytes([box_mesh], 0.02)
    fine = snowbuild.estimate_scan_bytes([box_mesh], 0.01)
    assert fine / coarse == pytest.approx(4.0, rel=0.01)


def test_estimate_is_conservative(box_mesh):
    ls = snowbuild.scan_convert([box_mesh], 0.01)
    assert snowbuild.estimate_scan_bytes([box_mesh], 0.01) > ls.memory_bytes


def test_band_too_narrow(box_mesh):
    with pytest.raises(ValueError, match=r"half width must be at least 2 voxels"):
        snowbuild.scan_convert([box_mesh], 0.1, half_width=1.0)


def test_degenerate_mesh_names_itself():
    # A closed tetrahedron far smaller than a voxel has no voxel inside it.
    tet = np.array([[0.01, 0.01, 0.01], [0.01 + 1e-5, 0.01, 0.01], [0.01, 0.01 + 1e-5, 0.01],
                    [0.01, 0.01, 0.01 + 1e-5]])
    mesh = snowbuild.Mesh("speck", tet, np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]))
    assert mesh.topology()["closed"]
    with pytest.raises(ValueError, match=r"mesh 'speck' produced an empty level set: .* use a smaller voxel"):
        snowbuild.scan_convert([mesh], 0.1)


def test_unwritable_directory(box_mesh, tmp_path):
    ls = snowbuild.scan_convert([box_mesh], 0.1)
    with pytest.raises(OSError, match=r"directory '.*missing' does not exist; create it first"):
        snowbuild.write_vdb(str(tmp_path / "missing" / "x.vdb"), [ls])


def test_missing_file(tmp_path):
    with pytest.raises(OSError, match=r"cannot read '.*nope\.vdb'"):
        snowbuild.read_vdb(str(tmp_path / "nope.vdb"))


def test_metadata_of_unsupported_type(box_mesh, tmp_path):
    ls = snowbuild.scan_convert([box_mesh], 0.1)
    with pytest.raises(TypeError, match=r"metadata 'settings' must be a bool, int, float or str"):
        snowbuild.write_vdb(str(tmp_path / "x.vdb"), [ls], {"settings": {"a": 1}})
