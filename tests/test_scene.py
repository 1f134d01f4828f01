"""Scene files (snowbuild.scene): objects to world space, settings with defaults, and clear refusals."""

import json
import os
import shutil

import numpy as np
import pytest

import snowbuild
from snowbuild import scene as sc

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")
T = [[1, 0, 0, 0.5], [0, 1, 0, -0.25], [0, 0, 1, 2.0], [0, 0, 0, 1]]


def write(tmp_path, data, name="scene.json"):
    p = tmp_path / name
    p.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return p


def test_example_scene_with_a_mesh_file():
    s = sc.load_scene(os.path.join(DATA, "pyramid_on_plane.json"))
    assert [o.name for o in s.objects] == ["ground", "pyramid"]
    meshes = s.meshes()
    assert [m.name for m in meshes] == ["ground", "pyramid"]
    assert [(m.vertex_count, m.triangle_count, m.quad_count) for m in meshes] == [(4, 0, 1), (5, 4, 1)]
    v, _, _ = s.objects[1].world_arrays()
    assert v[4].tolist() == pytest.approx([0.1, 0.0, 0.3])  # apex moved by the matrix
    gv, _, _ = s.objects[0].world_arrays()
    assert gv.min(axis=0).tolist() == [-0.6, -0.5, 0.0] and gv.max(axis=0).tolist() == [0.6, 0.5, 0.0]
    assert meshes[0].area == pytest.approx(1.2)
    # given settings kept, the others from snowbuild.BuildupSettings()
    assert s.settings["voxel_size"] == 0.04 and s.settings["temperature"] == -10.0 and s.settings["seed"] == 3
    assert s.settings["frames"] == 2
    defaults = snowbuild.BuildupSettings().to_dict()
    assert s.settings["alpha"] == defaults["alpha"] and s.settings["max_steps"] == defaults["max_steps"]
    assert set(s.settings) == {"voxel_size", "frames", *defaults}


def test_mesh_path_is_relative_to_the_scene_file(tmp_path, monkeypatch):
    shutil.copy(os.path.join(DATA, "pyramid.off"), tmp_path / "p.off")
    (tmp_path / "sub").mkdir()
    p = write(tmp_path / "sub", {"objects": [{"name": "a", "mesh": "../p.off"},
                                              {"name": "b", "mesh": str(tmp_path / "p.off")}]})
    monkeypatch.chdir(DATA)  # the working directory plays no part
    s = sc.load_scene(p)
    assert [m.vertex_count for m in s.meshes()] == [5, 5]


def test_primitives_in_world_space(tmp_path):
    p = write(tmp_path, {"objects": [
        {"name": "box", "primitive": "box", "size": [0.4, 0.6, 0.2], "matrix": T},
        {"name": "ball", "primitive": "sphere", "radius": 0.3, "segments": 16},
        {"name": "ground", "primitive": "plane"},
        {"name": "cube", "primitive": "box"},
    ]})
    s = sc.load_scene(p)
    v, t, q = s.objects[0].world_arrays()
    assert v.min(axis=0).tolist() == pytest.approx([0.3, -0.55, 1.9])
    assert v.max(axis=0).tolist() == pytest.approx([0.7, 0.05, 2.1])
    assert q.shape == (6, 4) and t.shape == (0, 3)
    bv, bt, bq = s.objects[1].world_arrays()
    assert np.linalg.norm(bv, axis=1) == pytest.approx(np.full(len(bv), 0.3))
    assert len(bv) == 2 + 16 * 7 and len(bt) == 32 and len(bq) == 16 * 6
    assert s.meshes()[1].topology()["closed"]
    assert s.meshes()[2].area == pytest.approx(4.0)  # default plane 2 x 2
    cube = snowbuild.scan_convert([s.meshes()[3]], voxel_size=0.05)
    assert cube.volume() == pytest.approx(1.0, rel=0.02)  # outward faces: a positive, exact volume


def test_a_mirroring_matrix_keeps_faces_outward(tmp_path):
    mirror = [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    s = sc.load_scene(write(tmp_path, {"objects": [{"name": "c", "primitive": "box", "matrix": mirror}]}))
    v, t, q = s.objects[0].world_arrays()
    a, b, c = v[q[:, 0]], v[q[:, 1]], v[q[:, 2]]
    normals = np.cross(b - a, c - a)
    centres = v[q].mean(axis=1)
    assert (np.einsum("ij,ij->i", normals, centres) > 0).all()


def test_buildup_settings_from_the_dict(tmp_path):
    s = sc.load_scene(write(tmp_path, {"objects": [{"name": "g", "primitive": "plane"}],
                                       "settings": {"temperature": -12.5, "radius": 0.07, "buffer_size": 64,
                                                    "seed": 9, "snowfall": 0.03, "alpha": 1}}))
    b = s.buildup_settings()
    assert isinstance(b, snowbuild.BuildupSettings)
    d = b.to_dict()
    assert d["temperature"] == -12.5 and d["radius"] == 0.07 and d["buffer_size"] == 64 and d["seed"] == 9
    assert d["snowfall"] == 0.03 and d["alpha"] == 1.0
    assert isinstance(s.settings["alpha"], float) and isinstance(s.settings["buffer_size"], int)


def test_overrides_are_validated_too(tmp_path):
    s = sc.load_scene(os.path.join(DATA, "box_on_plane.json"))
    s2 = s.with_settings({"seed": 5, "voxel_size": 0.05, "radius": None})
    assert s2.settings["seed"] == 5 and s2.settings["voxel_size"] == 0.05
    assert s2.settings["radius"] == s.settings["radius"] and s.settings["seed"] == 1
    with pytest.raises(ValueError, match=r"setting 'temperature' is 3\.0 but must be on \[-35, 0\]"):
        s.with_settings({"temperature": 3})


def test_digest_follows_the_geometry(tmp_path):
    base = {"objects": [{"name": "b", "primitive": "box", "matrix": T}], "settings": {"seed": 1}}
    d1 = sc.load_scene(write(tmp_path, base, "a.json")).digest()
    base["settings"]["seed"] = 2
    assert sc.load_scene(write(tmp_path, base, "b.json")).digest() == d1  # settings are not geometry
    base["objects"][0]["matrix"] = np.eye(4).tolist()
    assert sc.load_scene(write(tmp_path, base, "c.json")).digest() != d1


GROUND = {"name": "ground", "primitive": "plane"}
BAD_SCENES = [
    ({"objects": [{"name": "rock", "mesh": "meshes/rock.obj"}]},
     r"object 'rock': mesh file '.*meshes/rock\.obj' does not exist; fix the path \('mesh' paths are relative "
     r"to the scene file's folder\)"),
    ({"objects": [{"name": "b", "primitive": "box", "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}]},
     r"object 'b': 'matrix' must be 4 rows of 4 numbers \(row-major\), got shape \(3, 3\)"),
    ({"objects": [{"name": "b", "primitive": "box", "matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1]]}]},
     r"object 'b': 'matrix' must be 4 rows of 4 numbers"),
    ('{"objects": [{"name": "b", "primitive": "box", "matrix": '
     '[[1, 0, 0, NaN], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}]}',
     r"object 'b': 'matrix' has a NaN or infinite entry"),
    ({"objects": [{"name": "b", "primitive": "box", "matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]}]},
     r"object 'b': 'matrix' must be affine: its last row must be \[0, 0, 0, 1\]"),
    ({"objects": [{"name": "b", "primitive": "box", "matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1]]}]},
     r"object 'b': 'matrix' is singular"),
    ({"objects": [GROUND], "settings": {"temprature": -5}},
     r"settings: unknown setting 'temprature'; valid settings are: voxel_size, frames, temperature, radius, "),
    ({"objects": [GROUND], "settings": {"temperature": -40}},
     r"setting 'temperature' is -40\.0 but must be on \[-35, 0\]"),
    ({"objects": [GROUND], "settings": {"voxel_size": 0}}, r"setting 'voxel_size' is 0\.0 but must be on \[0\.0001, 10\] m"),
    ({"objects": [GROUND], "settings": {"voxel_size": "fine"}}, r"setting 'voxel_size' must be a number, got 'fine'"),
    ({"objects": [GROUND], "settings": {"radius": -0.1}}, r"setting 'radius' is -0\.1 but must be on \[0\.0001, 100\] m"),
    ({"objects": [GROUND], "settings": {"alpha": 1.5}}, r"setting 'alpha' is 1\.5 but must be on \[0\.001, 1\]"),
    ({"objects": [GROUND], "settings": {"buffer_size": 12.5}}, r"setting 'buffer_size' must be a whole number"),
    ({"objects": [GROUND], "settings": {"seed": -1}}, r"setting 'seed' is -1 but must be on \[0, "),
    ({"objects": [GROUND], "settings": {"frames": True}}, r"setting 'frames' must be a number, got True"),
    ('{"objects": [{"name": "ground", "primitive": "plane"}], "settings": {"snowfall": Infinity}}',
     r"setting 'snowfall' must be finite"),
    ({"objects": [{"name": "x", "primitive": "cone"}]},
     r"object 'x': unknown primitive 'cone'; choose one of plane, box, sphere"),
    ({"objects": [{"name": "x", "primitive": "box", "mesh": "a.obj"}]},
     r"object 'x': give exactly one of 'mesh' \(a file\) or 'primitive'"),
    ({"objects": [{"name": "x"}]}, r"object 'x': give exactly one of 'mesh'"),
    ({"objects": [{"name": "x", "primitive": "box", "radius": 2}]},
     r"object 'x': unknown key 'radius'; valid keys here are: name, primitive, size, matrix"),
    ({"objects": [{"name": "x", "primitive": "box", "size": [1, 2]}]},
     r"object 'x': 'size' must be one number or a list of 3, got 2 values"),
    ({"objects": [{"name": "x", "primitive": "sphere", "radius": 0}]},
     r"object 'x': 'radius' must be a positive finite number"),
    ({"objects": [GROUND, GROUND]}, r"object 'ground': the name is used twice"),
    ({"objects": [{"primitive": "box"}]}, r"objects\[0\] needs a non-empty 'name' string"),
    ({"objects": []}, r"'objects' must be a non-empty list"),
    ({"objects": [GROUND], "setting": {}}, r"unknown top-level key 'setting'; valid keys are: objects, settings"),
    ([1, 2], r"the scene must be a JSON object"),
    ('{"objects": [', r"scene\.json:1:14: not valid JSON"),
]


@pytest.mark.parametrize("data, message", BAD_SCENES, ids=[str(i) for i in range(len(BAD_SCENES))])
def test_bad_scenes_name_the_object_and_the_fix(tmp_path, data, message):
    p = write(tmp_path, data)
    with pytest.raises(ValueError, match=message) as info:
        sc.load_scene(p)
    assert str(p) in str(info.value)


def test_malformed_mesh_file_names_object_and_line(tmp_path):
    (tmp_path / "broken.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    p = write(tmp_path, {"objects": [{"name": "statue", "mesh": "broken.obj"}]})
    with pytest.raises(ValueError, match=r"object 'statue': .*broken\.obj:4: face uses vertex 9"):
        sc.load_scene(p)


def test_missing_scene_file(tmp_path):
    with pytest.raises(ValueError, match=r"scene file '.*nothing\.json' does not exist"):
        sc.load_scene(tmp_path / "nothing.json")


def test_geometry_digest_ignores_float_noise_and_names_what_moved():
    from snowbuild.scene import box_mesh, geometry_differences, geometry_digest
    v, t, q = box_mesh(1.0, 1.0, 1.0)
    sphere = v * 0.5 + 2.0
    before = geometry_digest([("Box", v + 0.9, t, q), ("Ball", sphere, t, q)])
    noisy = v + 0.9 + 6e-8 * np.sign(np.sin(np.arange(v.size))).reshape(v.shape)  # a few float32 ulps
    assert geometry_digest([("Box", noisy, t, q), ("Ball", sphere, t, q)]) == before
    moved = geometry_digest([("Box", v + 0.901, t, q), ("Ball", sphere, t, q)])
    assert moved != before
    assert geometry_differences(before, moved) == "'Box' moved or changed shape"
    assert geometry_differences(before, geometry_digest([("Box", v + 0.9, t, q)])) == "'Ball' is missing"
