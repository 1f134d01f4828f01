"""Mesh file readers (snowbuild.meshio): OBJ, PLY (ascii and binary) and OFF, read back to known numbers."""

import struct

import numpy as np
import pytest

import snowbuild
from snowbuild import meshio
from conftest import box, polyhedron_volume

CUBE_V, CUBE_Q = box(lo=(-0.5, -0.5, 0.0), hi=(0.5, 0.5, 1.0))


def triangulated(t, q):
    return np.vstack([t.reshape(-1, 3), q[:, [0, 1, 2]], q[:, [0, 2, 3]]])


def faces_as_points(v, t, q):
    """Each face as its sorted tuple of corner coordinates: independent of vertex numbering."""
    out = []
    for f in list(t) + list(q):
        out.append(tuple(sorted(tuple(np.round(v[i], 9)) for i in f)))
    return sorted(out)


def cube_obj_text():
    lines = ["# a unit cube, quads, negative indices and v/vt/vn corners", "o cube", "mtllib none.mtl"]
    for x, y, z in CUBE_V:
        lines.append(f"v {x} {y} {z}")
    lines += ["vt 0 0", "vn 0 0 1", "s off", "usemtl snow"]
    n = len(CUBE_V)
    forms = ["{}", "{}/1", "{}//1", "{}/1/1"]
    for k, quad in enumerate(CUBE_Q):
        # negative (relative) indices for odd faces, positive 1-based for even faces
        idx = [i - n if k % 2 else i + 1 for i in quad]
        lines.append("f " + " ".join(forms[(k + j) % 4].format(i) for j, i in enumerate(idx)) + "  # face")
    return "\n".join(lines) + "\n"


def test_obj_cube_with_quads_and_negative_indices(tmp_path):
    p = tmp_path / "cube.obj"
    p.write_text(cube_obj_text())
    v, t, q = meshio.read_mesh(p)
    assert v.dtype == np.float64 and v.shape == (8, 3)
    assert t.shape == (0, 3) and q.shape == (6, 4)
    assert np.array_equal(v, CUBE_V)
    assert np.array_equal(q, CUBE_Q)
    assert polyhedron_volume(v, triangulated(t, q)) == pytest.approx(1.0)


def test_obj_ngon_fan_and_continuation(tmp_path):
    # A regular hexagon in one 'f' line split with a backslash, plus a triangle using relative indices.
    ang = np.arange(6) * np.pi / 3
    hexv = np.stack([np.cos(ang), np.sin(ang), np.zeros(6)], -1)
    text = "".join(f"v {x:.17g} {y:.17g} {z}\n" for x, y, z in hexv)
    text += "f 1 2 3 \\\n  4 5 6\n"
    text += "v 0 0 1\nf -1 -7 -6\n"  # apex, vertex 1, vertex 2
    p = tmp_path / "hex.OBJ"  # extension case does not matter
    p.write_text(text)
    v, t, q = meshio.read_mesh(p)
    assert v.shape == (7, 3) and q.shape == (0, 4)
    assert t.tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5], [6, 0, 1]]
    # the fan covers the hexagon exactly: area 3 sqrt(3) / 2
    tri = v[t[:4]]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    assert area == pytest.approx(1.5 * np.sqrt(3))


def ply_header(fmt, nv, nf, vertex_props=("float x", "float y", "float z"), face="property list uchar int vertex_indices",
               extra=""):
    return ("ply\n" f"format {fmt} 1.0\n" "comment made by a test\n" f"element vertex {nv}\n"
            + "".join(f"property {p}\n" for p in vertex_props)
            + f"element face {nf}\n{face}\n" + extra + "end_header\n")


def test_ply_ascii_with_extra_properties_and_elements(tmp_path):
    # vertices carry normals and colours; faces a flag; an extra 'edge' element follows
    props = ("double x", "double y", "double z", "float nx", "float ny", "float nz", "uchar red")
    head = ply_header("ascii", 8, 7, props, "property uchar flag\nproperty list uchar int vertex_indices",
                      "element edge 1\nproperty int vertex1\nproperty int vertex2\n")
    body = "".join(f"{x} {y} {z} 0 0 1 255\n" for x, y, z in CUBE_V)
    # the -z face as two triangles, the others as quads
    b = CUBE_Q[0]
    body += f"1 3 {b[0]} {b[1]} {b[2]}\n1 3 {b[0]} {b[2]} {b[3]}\n"
    body += "".join("0 4 " + " ".join(map(str, f)) + "\n" for f in CUBE_Q[1:])
    body += "0 1\n"
    p = tmp_path / "cube.ply"
    p.write_text(head + body)
    v, t, q = meshio.read_mesh(p)
    assert np.array_equal(v, CUBE_V)
    assert t.tolist() == [[0, 2, 3], [0, 3, 1]]
    assert np.array_equal(q, CUBE_Q[1:])
    assert polyhedron_volume(v, triangulated(t, q)) == pytest.approx(1.0)


@pytest.mark.parametrize("mixed", [False, True], ids=["uniform-triangles", "mixed-polygons"])
def test_ply_binary_little_endian(tmp_path, mixed):
    if mixed:  # quads and a pentagon: the record-by-record path
        verts = np.vstack([CUBE_V, [[0.0, 0.0, 1.5]]])
        faces = [list(f) for f in CUBE_Q]
        faces[5] = [4, 5, 7, 6]
        faces.append([0, 1, 5, 8, 4])  # a pentagon (not part of the closed cube)
    else:  # the cube as 12 triangles: the uniform fast path
        verts = CUBE_V
        tq = triangulated(np.zeros((0, 3), int), CUBE_Q)
        faces = [list(f) for f in tq]
    head = ply_header("binary_little_endian", len(verts), len(faces),
                      face="property list uchar uint vertex_index").encode()
    data = b"".join(struct.pack("<fff", *xyz) for xyz in verts)
    data += b"".join(struct.pack("<B", len(f)) + struct.pack(f"<{len(f)}I", *f) for f in faces)
    p = tmp_path / "cube.ply"
    p.write_bytes(head + data)
    v, t, q = meshio.read_mesh(p)
    assert np.array_equal(v, verts.astype(np.float32).astype(np.float64))
    if mixed:
        assert np.array_equal(q, np.array(faces[:6]))
        assert t.tolist() == [[0, 1, 5], [0, 5, 8], [0, 8, 4]]
    else:
        assert q.shape == (0, 4) and t.shape == (12, 3)
        assert np.array_equal(t, np.array(faces))
        assert polyhedron_volume(v, t) == pytest.approx(1.0)


def test_ply_binary_big_endian(tmp_path):
    head = ply_header("binary_big_endian", 8, 6, ("double x", "double y", "double z"),
                      "property list int short vertex_indices").encode()
    data = b"".join(struct.pack(">ddd", *xyz) for xyz in CUBE_V)
    data += b"".join(struct.pack(">i4h", 4, *f) for f in CUBE_Q)
    p = tmp_path / "cube.ply"
    p.write_bytes(head + data)
    v, t, q = meshio.read_mesh(p)
    assert np.array_equal(v, CUBE_V) and np.array_equal(q, CUBE_Q) and t.shape == (0, 3)


@pytest.mark.parametrize("counts_on_header_line", [False, True])
def test_off_with_comments(tmp_path, counts_on_header_line):
    head = "OFF 8 6 12\n" if counts_on_header_line else "OFF\n# counts follow\n\n8 6 12\n"
    body = "".join(f"{x} {y} {z}  # vertex {i}\n" for i, (x, y, z) in enumerate(CUBE_V))
    body += "# faces\n" + "".join("4 " + " ".join(map(str, f)) + " 0.5 0.5 0.5\n" for f in CUBE_Q)
    p = tmp_path / "cube.off"
    p.write_text(head + body)
    v, t, q = meshio.read_mesh(p)
    assert np.array_equal(v, CUBE_V) and np.array_equal(q, CUBE_Q) and t.shape == (0, 3)


def test_shipped_pyramid_and_scan_conversion(tmp_path):
    # The example mesh of tests/data, through Mesh and scan_convert: volume of a 0.4 x 0.4 x 0.3 pyramid.
    import os
    v, t, q = meshio.read_mesh(os.path.join(os.path.dirname(__file__), "data", "pyramid.off"))
    assert (len(v), len(t), len(q)) == (5, 4, 1)
    assert v[4].tolist() == [0.0, 0.0, 0.3]
    expected = 0.4 * 0.4 * 0.3 / 3
    assert polyhedron_volume(v, triangulated(t, q)) == pytest.approx(expected)
    ls = snowbuild.scan_convert([snowbuild.Mesh("pyramid", v, t, q)], voxel_size=0.01)
    assert ls.volume() == pytest.approx(expected, rel=0.05)


def test_same_mesh_in_all_three_formats(tmp_path):
    obj = tmp_path / "c.obj"
    obj.write_text(cube_obj_text())
    off = tmp_path / "c.off"
    off.write_text("OFF\n8 6 0\n" + "".join(f"{x} {y} {z}\n" for x, y, z in CUBE_V)
                   + "".join("4 " + " ".join(map(str, f)) + "\n" for f in CUBE_Q))
    ply = tmp_path / "c.ply"
    ply.write_text(ply_header("ascii", 8, 6) + "".join(f"{x} {y} {z}\n" for x, y, z in CUBE_V)
                   + "".join("4 " + " ".join(map(str, f)) + "\n" for f in CUBE_Q))
    got = [faces_as_points(*meshio.read_mesh(p)) for p in (obj, off, ply)]
    assert got[0] == got[1] == got[2]
    assert len(got[0]) == 6


BAD = [
    ("obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", r"bad\.obj:4: face uses vertex 4 but only 3 vertices"),
    ("obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", r"bad\.obj:4: face uses vertex index 0"),
    ("obj", "v 0 0 0\nv 1 0 0\nf -3 1 2\n", r"bad\.obj:3: face uses vertex -3 but only 2"),
    ("obj", "v 0 0\n", r"bad\.obj:1: vertex needs 3 coordinates, got 2"),
    ("obj", "v 0 0 zero\n", r"bad\.obj:1: vertex coordinates must be numbers"),
    ("obj", "v 0 0 0\nv 1 0 0\nv 0 1 nan\nf 1 2 3\n", r"bad\.obj:3: vertex 2 has a NaN or infinite"),
    ("obj", "v 0 0 0\nv 1 0 0\nf 1 2\n", r"bad\.obj:3: face needs at least 3 corners, got 2"),
    ("obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", r"bad\.obj:4: face corner 'x' is not a vertex index"),
    ("obj", "# nothing\n", r"bad\.obj: no vertices"),
    ("obj", "v 0 0 0\n", r"bad\.obj: no faces"),
    ("off", "PFF\n3 1 0\n", r"bad\.off:1: expected an 'OFF' header, got 'PFF'"),
    ("off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", r"bad\.off:6: face 0 uses vertex 3 but the file has 3"),
    ("off", "OFF\n3 1 0\n0 0 0\n1 0 0\n", r"bad\.off: the header announces 3 vertices and 1 faces but the file "
                                          r"has only 2 data lines"),
    ("off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n", r"bad\.off:6: face 0 announces 4 corners but lists 3"),
    ("off", "OFF\nthree 1 0\n", r"bad\.off:2: counts must be integers"),
    ("off", "OFF BINARY\n", r"bad\.off:1: binary OFF is not supported"),
    ("ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nelement face 0\n"
            "property list uchar int vertex_indices\nend_header\n0 0\n",
     r"bad\.ply:3: the vertex element has no 'z' property"),
    ("ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n",
     r"bad\.ply: face 0 uses vertex 5 but the file has 3 vertices"),
    ("ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n",
     r"bad\.ply: file ends after 2 of the 3 'vertex' records"),
    ("ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
            "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 zero 0\n3 0 0 0\n",
     r"bad\.ply:10: 'vertex' record 0: values must be numbers"),
    ("ply", "ply\nformat binary_middle_endian 1.0\nend_header\n", r"bad\.ply:2: unsupported PLY format"),
    ("ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
            "end_header\n0 0 0\n", r"bad\.ply: PLY header has no 'face' element"),
    ("ply", "solid cube\nendsolid\n", r"bad\.ply: not a PLY file"),
]


@pytest.mark.parametrize("ext, text, message", BAD, ids=[f"{b[0]}-{i}" for i, b in enumerate(BAD)])
def test_bad_files_name_the_file_and_what_is_wrong(tmp_path, ext, text, message):
    p = tmp_path / f"bad.{ext}"
    p.write_text(text)
    with pytest.raises(ValueError, match=message):
        meshio.read_mesh(p)


def test_truncated_binary_ply(tmp_path):
    head = ply_header("binary_little_endian", 3, 1).encode()
    data = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0) + struct.pack("<B2i", 3, 0, 1)  # one index short
    p = tmp_path / "short.ply"
    p.write_bytes(head + data)
    with pytest.raises(ValueError, match=r"short\.ply: file ends inside element 'face'"):
        meshio.read_mesh(p)


def test_unknown_extension_lists_supported(tmp_path):
    p = tmp_path / "model.stl"
    p.write_text("solid x\n")
    with pytest.raises(ValueError, match=r"model\.stl: unknown mesh file type '\.stl'; supported: \.obj, \.off, \.ply"):
        meshio.read_mesh(p)


def test_missing_file_is_oserror(tmp_path):
    with pytest.raises(FileNotFoundError):
        meshio.read_mesh(tmp_path / "nowhere.obj")
