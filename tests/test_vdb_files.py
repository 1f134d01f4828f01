"""VDB files: our grids, our metadata, and readable by another tool (Debian's python3-openvdb)."""

import os
import subprocess
import textwrap

import numpy as np
import pytest

import snowbuild


@pytest.fixture
def frame_file(tmp_path, sphere_level_set):
    dual = snowbuild.DualLevelSet(sphere_level_set)
    path = str(tmp_path / "frame_0007.vdb")
    meta = {"frame": 7, "temperature": -2.0, "seed": 42, "scene": "sphere", "wind": False}
    snowbuild.write_vdb(path, [dual.surface, dual.solid, dual.snow_layer()], meta)
    return path


def test_round_trip_keeps_grids_and_metadata(frame_file, sphere_level_set):
    grids, meta = snowbuild.read_vdb(frame_file)
    assert set(grids) == {"surface", "solid", "snow"}
    assert meta["frame"] == 7 and meta["temperature"] == -2.0 and meta["seed"] == 42
    assert meta["scene"] == "sphere" and meta["wind"] is False
    assert meta["snowbuild_version"] == snowbuild.__version__
    pts = np.random.default_rng(3).uniform(-1.1, 1.1, size=(500, 3))
    assert np.array_equal(grids["solid"].sample(pts), sphere_level_set.sample(pts))
    assert grids["surface"].volume() == pytest.approx(sphere_level_set.volume())


def test_no_temporary_file_left(frame_file):
    assert os.listdir(os.path.dirname(frame_file)) == ["frame_0007.vdb"]


def test_independent_reader_sees_level_sets(frame_file, sphere_level_set):
    # Debian's python3-openvdb (Boost.Python) in its own process: no shared state with our module.
    script = textwrap.dedent(f"""
        import json
        import pyopenvdb as openvdb
        grids, meta = openvdb.readAll({frame_file!r})
        out = {{"meta": {{k: (v if isinstance(v, (int, float, str, bool)) else str(v)) for k, v in meta.items()}},
                "grids": {{}}}}
        for g in grids:
            out["grids"][g.name] = {{
                "class": g.gridClass, "voxel": list(g.transform.voxelSize()),
                "active": g.activeVoxelCount(), "background": g.background,
                "value_at_origin": g.getConstAccessor().getValue((0, 0, 0)),
                "value_at_50_0_0": g.getConstAccessor().getValue((50, 0, 0)),
            }}
        print(json.dumps(out))
    """)
    proc = subprocess.run(["/usr/bin/python3", "-c", script], capture_output=True, text=True, timeout=60,
                          env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    assert proc.returncode == 0, proc.stderr
    import json
    out = json.loads(proc.stdout)
    assert out["meta"]["frame"] == 7
    assert out["meta"]["snowbuild_version"] == snowbuild.__version__
    assert set(out["grids"]) == {"surface", "solid", "snow"}
    solid = out["grids"]["solid"]
    assert solid["class"] == "level set"
    assert solid["voxel"] == pytest.approx([0.02] * 3)
    assert solid["active"] == sphere_level_set.active_voxel_count
    # Standard OpenVDB convention: voxel (50,0,0) is centred at x = 50 * dx = 1.0, on the sphere.
    assert solid["value_at_50_0_0"] == pytest.approx(0.0, abs=0.002)
    assert solid["value_at_origin"] == pytest.approx(-solid["background"])  # deep inside: -background


def test_version_is_the_same_everywhere():
    import tomllib
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, "pyproject.toml"), "rb") as f:
        assert tomllib.load(f)["project"]["version"] == snowbuild.__version__


def test_gil_is_released_during_scan_conversion(sphere_mesh):
    # A second Python thread keeps running while the native call works.
    import threading
    ticks = []
    done = threading.Event()

    def tick():
        while not done.is_set():
            ticks.append(1)
            done.wait(0.001)

    t = threading.Thread(target=tick)
    t.start()
    snowbuild.scan_convert([sphere_mesh], 0.01)
    done.set()
    t.join()
    assert len(ticks) > 10


def test_grid_with_an_offset_transform_is_refused(tmp_path):
    """The engine maps world to index as p / dx: a level set from another tool whose transform is
    translated would be snowed on in the wrong place, so it is refused with the fix."""
    path = str(tmp_path / "offset.vdb")
    script = textwrap.dedent(f"""
        import pyopenvdb as openvdb
        g = openvdb.createLevelSetSphere(0.5, center=(0, 0, 0), voxelSize=0.05, halfWidth=6.0)
        g.transform = openvdb.createLinearTransform(voxelSize=0.05)
        g.transform.translate((0.3, 0.0, 0.0))
        g.name = "solid"
        openvdb.write({path!r}, grids=[g])
    """)
    proc = subprocess.run(["/usr/bin/python3", "-c", script], capture_output=True, text=True, timeout=60,
                          env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    assert proc.returncode == 0, proc.stderr
    grids, _ = snowbuild.read_vdb(path)
    with pytest.raises(ValueError, match=r"grid 'solid' has a transform other than a plain voxel scale"):
        snowbuild.Simulation(grids["solid"], snowbuild.BuildupSettings())
