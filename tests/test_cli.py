"""The command line and the frame driver: python3 -m snowbuild run/free, snowbuild.bake, on a tiny scene.

Every VDB written is read back by Debian's python3-openvdb in its own process (no shared state with our
module); resumed bakes must give the same voxels as one bake straight through.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

import snowbuild
from snowbuild import bake, cli
from snowbuild import scene as sc

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")
SCENE = os.path.join(DATA, "box_on_plane.json")  # voxel 0.04, radius 0.05, 3 frames: well under a second
ENV = dict(os.environ)
NO_PYTHONPATH = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}

pytestmark = pytest.mark.skipif(not hasattr(snowbuild, "Simulation"), reason="the buildup engine is not built")


def snowbuild_cmd(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "snowbuild", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=ENV)


DUMP = textwrap.dedent("""
    import hashlib, json, sys
    import numpy as np
    import pyopenvdb as openvdb
    out = {}
    for path in sys.argv[1:]:
        grids, meta = openvdb.readAll(path)
        entry = {"meta": {k: v for k, v in meta.items() if isinstance(v, (int, float, str, bool))}, "grids": {}}
        for g in grids:
            lo, hi = g.evalActiveVoxelBoundingBox()
            shape = tuple(max(h - l + 1, 0) for l, h in zip(lo, hi))  # no snow yet: an empty layer
            a = np.zeros(shape, np.float32)
            if a.size:
                g.copyToArray(a, ijk=lo)
            entry["grids"][g.name] = {"class": g.gridClass, "active": g.activeVoxelCount(), "bbox": [lo, hi],
                                      "sha": hashlib.sha256(a.tobytes()).hexdigest(), "voxel": g.transform.voxelSize()[0]}
        out[path] = entry
    print(json.dumps(out))
""")


def read_independently(paths):
    """{path: {"meta": ..., "grids": {name: {...}}}} as Debian's pyopenvdb sees the files."""
    proc = subprocess.run(["/usr/bin/python3", "-c", DUMP, *map(str, paths)], capture_output=True, text=True,
                          timeout=120, env=NO_PYTHONPATH)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def own_files(directory):
    return sorted(n for n in os.listdir(directory) if n.startswith("snow_"))


def frame_names(last):
    return sorted([f"snow_{f:04d}.vdb" for f in range(last + 1)] + [f"snow_{f:04d}.json" for f in range(last + 1)])


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """Frames 0-4 baked in one go, on one thread (the resumed bakes below run on all cores)."""
    out = tmp_path_factory.mktemp("straight")
    proc = snowbuild_cmd("run", SCENE, "--out", out, "--frames", "1-4", "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    return out, proc


def test_end_to_end(straight):
    out, proc = straight
    lines = proc.stdout.splitlines()
    frame_lines = [ln for ln in lines if ln.startswith("frame ")]
    assert [ln.split()[1] for ln in frame_lines] == ["0/4", "1/4", "2/4", "3/4", "4/4"]
    assert all(" s  " in ln for ln in frame_lines)
    assert all("deposited" in ln and "added" in ln and "m3" in ln for ln in frame_lines[1:])
    assert proc.stderr == ""
    assert own_files(out) == frame_names(4)
    assert sorted(os.listdir(out)) == own_files(out)  # no temporary file left

    seen = read_independently([out / f"snow_{f:04d}.vdb" for f in range(5)])
    jsons = [json.loads((out / f"snow_{f:04d}.json").read_text()) for f in range(5)]
    settings = sc.load_scene(SCENE).settings
    for f in range(5):
        entry = seen[str(out / f"snow_{f:04d}.vdb")]
        assert set(entry["grids"]) == {"surface", "solid", "snow"}
        assert all(g["class"] == "level set" and g["voxel"] == pytest.approx(0.04) for g in entry["grids"].values())
        meta = entry["meta"]
        assert meta["frame"] == f
        assert meta["setting_seed"] == 1 and meta["setting_radius"] == 0.05 and meta["setting_voxel_size"] == 0.04
        assert meta["half_width"] == 4.0  # max(3, ceil(0.05 / 0.04) + 2)
        assert meta["emission_carry"] == jsons[f]["emission_carry"]
        assert jsons[f]["frame"] == f and jsons[f]["format"] == "snowbuild-frame"
        assert jsons[f]["settings"] == {k: v for k, v in settings.items() if k != "frames"}
        for key, value in jsons[f]["statistics"].items():
            assert meta[f"stat_{key}"] == value
        if f:
            assert meta["stat_emitted"] > 0 and meta["stat_deposits"] > 0 and meta["stat_volume_added"] > 0
            assert "frame_seconds" in jsons[f]["timings"] and "write_seconds" in jsons[f]["timings"]
    # The solid never changes; frame 0 is the scene before any snow; then the surface grows every frame.
    solid = {seen[str(out / f"snow_{f:04d}.vdb")]["grids"]["solid"]["sha"] for f in range(5)}
    assert len(solid) == 1
    g0 = seen[str(out / "snow_0000.vdb")]["grids"]
    assert g0["surface"]["sha"] == g0["solid"]["sha"]
    assert not jsons[0]["statistics"] and "scan_seconds" in jsons[0]["timings"]
    surfaces = [seen[str(out / f"snow_{f:04d}.vdb")]["grids"]["surface"]["sha"] for f in range(5)]
    assert len(set(surfaces)) == 5


def test_snow_volume_matches_the_statistics(straight):
    # The surface grid of frame N holds the snow the statistics say was added (measured by our reader).
    out, _ = straight
    volumes = [snowbuild.read_vdb(str(out / f"snow_{f:04d}.vdb"))[0]["surface"].volume() for f in range(5)]
    added = [json.loads((out / f"snow_{f:04d}.json").read_text())["statistics"]["volume_added"] for f in range(1, 5)]
    assert all(b > a for a, b in zip(volumes, volumes[1:]))
    assert volumes[-1] - volumes[0] == pytest.approx(sum(added), rel=0.25)


def test_resume_equals_a_straight_bake(straight, tmp_path):
    full, _ = straight
    out = tmp_path / "resumed"
    first = snowbuild_cmd("run", SCENE, "--out", out, "--frames", "1-2")
    assert first.returncode == 0, first.stderr
    assert own_files(out) == frame_names(2)
    second = snowbuild_cmd("run", SCENE, "--out", out, "--frames", "1-4")
    assert second.returncode == 0, second.stderr
    assert "resuming after frame 2" in second.stdout
    assert [ln.split()[1] for ln in second.stdout.splitlines() if ln.startswith("frame ")] == ["3/4", "4/4"]
    assert own_files(out) == frame_names(4)
    a = read_independently([full / f"snow_{f:04d}.vdb" for f in range(5)])
    b = read_independently([out / f"snow_{f:04d}.vdb" for f in range(5)])
    for f in range(5):
        ga, gb = a[str(full / f"snow_{f:04d}.vdb")]["grids"], b[str(out / f"snow_{f:04d}.vdb")]["grids"]
        for name in ("surface", "solid", "snow"):
            assert ga[name]["active"] == gb[name]["active"], (f, name)
            assert ga[name]["bbox"] == gb[name]["bbox"], (f, name)
            assert ga[name]["sha"] == gb[name]["sha"], (f, name)
        sa = json.loads((full / f"snow_{f:04d}.json").read_text())
        sb = json.loads((out / f"snow_{f:04d}.json").read_text())
        strip = lambda s: {k: v for k, v in s["statistics"].items() if not k.startswith("time_")}  # noqa: E731
        assert strip(sa) == strip(sb) and sa["emission_carry"] == sb["emission_carry"]

    # Asked again for frames it has: nothing is rewritten.
    before = {n: os.stat(out / n).st_mtime_ns for n in own_files(out)}
    third = snowbuild_cmd("run", SCENE, "--out", out, "--frames", "3")
    assert third.returncode == 0 and "already" in third.stdout
    assert {n: os.stat(out / n).st_mtime_ns for n in own_files(out)} == before

    # A frame whose JSON is missing is incomplete: it is baked again, to the same voxels.
    os.remove(out / "snow_0004.json")
    fourth = snowbuild_cmd("run", SCENE, "--out", out, "--frames", "4")
    assert fourth.returncode == 0, fourth.stderr
    assert [ln.split()[1] for ln in fourth.stdout.splitlines() if ln.startswith("frame ")] == ["4/4"]
    c = read_independently([out / "snow_0004.vdb"])[str(out / "snow_0004.vdb")]["grids"]
    assert c["surface"]["sha"] == a[str(full / "snow_0004.vdb")]["grids"]["surface"]["sha"]


def test_other_settings_are_refused_in_a_used_directory(straight, tmp_path):
    out = tmp_path / "cache"
    assert snowbuild_cmd("run", SCENE, "--out", out, "--frames", "1").returncode == 0
    proc = snowbuild_cmd("run", SCENE, "--out", out, "--frames", "2", "--seed", "7")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"snowbuild: error: {out} holds frame 0 baked with different settings (seed: 1 in the cache, 7 now); "
        f"bake into a new directory or free this cache first"]
    assert own_files(out) == frame_names(1)
    # other geometry, same settings
    with open(SCENE) as f:
        data = json.load(f)
    data["objects"][1]["size"] = [0.3, 0.3, 0.25]
    moved = tmp_path / "moved.json"
    moved.write_text(json.dumps(data))
    proc = snowbuild_cmd("run", moved, "--out", out, "--frames", "2")
    assert proc.returncode == 2 and "of a different scene (the geometry changed: 'crate' moved or changed shape)" in proc.stderr


def test_inspect_gives_the_answer_bake_acts_on(tmp_path):
    """bake.inspect is the one reading of a cache: the add-on's panel shows it, Bake refuses on it."""
    out = tmp_path / "cache"
    scene = sc.load_scene(SCENE)
    assert bake.inspect(out, scene.settings).empty
    assert snowbuild_cmd("run", SCENE, "--out", out, "--frames", "1").returncode == 0
    state = bake.inspect(out, dict(scene.settings, frames=3), scene.digest())
    assert (state.last_frame, state.wanted, state.mismatch, state.resumable) == (1, 3, "", True)
    other = bake.inspect(out, dict(scene.settings, seed=7))
    assert not other.resumable and "seed: 1 in the cache, 7 now" in other.mismatch
    moved = bake.inspect(out, dict(scene.settings, frames=3), "another digest")
    assert not moved.resumable and "of a different scene (the geometry changed)" in moved.mismatch
    with pytest.raises(bake.CacheMismatch, match="of a different scene"):
        bake.Bake(scene.meshes(), dict(scene.settings, frames=3), out, digest="another digest").run()


def test_free_removes_only_its_own_files(straight, tmp_path):
    out = tmp_path / "cache"
    assert snowbuild_cmd("run", SCENE, "--out", out, "--frames", "1").returncode == 0
    keep = ["notes.txt", "snow_final.vdb", "snow_12.vdb", "snow_0001.vdb.bak", "mysnow_0001.json"]
    for name in keep:
        (out / name).write_text("mine")
    (out / "snow_0009.json.tmp123").write_text("")  # a temporary a killed bake left
    (out / "sub").mkdir()
    (out / "sub" / "snow_0000.vdb").write_text("not at the top")
    proc = snowbuild_cmd("free", out)
    assert proc.returncode == 0 and "removed 5 files" in proc.stdout
    assert sorted(os.listdir(out)) == sorted(keep + ["sub"])
    assert all((out / n).read_text() == "mine" for n in keep)
    assert os.listdir(out / "sub") == ["snow_0000.vdb"]
    assert bake.free(tmp_path / "does-not-exist") == []


def test_free_keeps_an_unbound_vdb_unless_its_metadata_names_its_frame(straight, tmp_path):
    import shutil
    import snowbuild
    out = tmp_path / "cache"
    assert snowbuild_cmd("run", SCENE, "--out", out, "--frames", "1").returncode == 0
    shutil.copy(out / "snow_0001.vdb", out / "snow_0005.vdb")  # another frame's file under this name
    grids, _ = snowbuild.read_vdb(str(out / "snow_0001.vdb"))
    snowbuild.write_vdb(str(out / "snow_0006.vdb"), list(grids.values()))  # someone's VDB: no frame stamp
    snowbuild.write_vdb(str(out / "snow_0007.vdb"), list(grids.values()), {"frame": 7})  # a killed bake's
    (out / "snow_0008.vdb").write_bytes(b"not a vdb")
    before = {n: (out / n).read_bytes() for n in ("snow_0005.vdb", "snow_0006.vdb", "snow_0008.vdb")}
    removed = sorted(os.path.basename(p) for p in bake.free(out))
    assert removed == ["snow_0000.json", "snow_0000.vdb", "snow_0001.json", "snow_0001.vdb", "snow_0007.vdb"]
    assert {n: (out / n).read_bytes() for n in before} == before


@pytest.mark.parametrize("args, message", [
    (["--frames", "two"], r"--frames must be N \(frames 1\.\.N\) or FIRST-LAST"),
    (["--frames", "5-2"], r"--frames 5-2: need 0 <= FIRST <= LAST"),
    (["--temperature", "5"], r"setting 'temperature' is 5\.0 but must be on \[-35, 0\]"),
    (["--voxel-size", "-0.1"], r"setting 'voxel_size' is -0\.1 but must be on \[0\.0001, 10\] m"),
    (["--threads", "-2"], r"--threads must be >= 0"),
])
def test_bad_arguments(tmp_path, capsys, args, message):
    import re
    code = cli.main(["run", SCENE, "--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("snowbuild: error: ") and err.count("\n") == 1
    assert re.search(message, err), err
    assert not (tmp_path / "o").exists()


def test_bad_scenes_exit_2_with_one_line(tmp_path):
    missing = tmp_path / "missing.json"
    missing.write_text(json.dumps({"objects": [{"name": "rock", "mesh": "rock.obj"}]}))
    badkey = tmp_path / "badkey.json"
    badkey.write_text(json.dumps({"objects": [{"name": "g", "primitive": "plane"}], "settings": {"wind": 3}}))
    cases = [(missing, f"object 'rock': mesh file '{tmp_path}/rock.obj' does not exist"),
             (badkey, "unknown setting 'wind'; valid settings are: voxel_size, frames, temperature"),
             (tmp_path / "nothing.json", "scene file")]
    for path, message in cases:
        proc = snowbuild_cmd("run", path, "--out", tmp_path / "o")
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("snowbuild: error: ") and message in lines[0], lines
        assert proc.stdout == ""
    assert snowbuild_cmd("run", SCENE).returncode == 2  # argparse: --out is required


def test_ctrl_c_keeps_finished_frames(tmp_path):
    out = tmp_path / "cache"
    # heavy snowfall: a few tenths of a second per frame, so the signal lands inside a frame
    proc = subprocess.Popen([sys.executable, "-m", "snowbuild", "run", SCENE, "--out", str(out), "--frames", "60",
                             "--snowfall", "0.3"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        for line in proc.stdout:
            if line.startswith("frame 1/"):
                break
        proc.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        rest, err = proc.communicate(timeout=60)
        stopped_in = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    k = bake.cached_frames(out)
    assert 1 <= k < 60
    assert f"snowbuild: canceled at frame {k + 1}; frames 0-{k} are in {out}" in err
    assert own_files(out) == frame_names(k)  # no partial frame, no temporary
    assert stopped_in < 10


# ---- the driver as the add-on uses it --------------------------------------------------------------


def test_bake_reports_and_cancels_through_the_interrupter(tmp_path):
    scene = sc.load_scene(SCENE)
    events = []
    interrupter = snowbuild.Interrupter()

    def progress(p):
        events.append((p.kind, p.frame, p.last))
        if p.kind == "frame" and p.frame == 1:
            interrupter.cancel()  # as the add-on's cancel button would, between two frames

    job = bake.Bake.from_scene(scene, tmp_path / "c", progress=progress, interrupter=interrupter)
    result = job.run(1, 3)
    assert result.canceled and result.canceled_at == 2 and result.message == "canceled at frame 2"
    assert result.written == [0, 1]
    assert events == [("scan", 0, 3), ("frame", 0, 3), ("frame", 1, 3), ("canceled", 2, 3)]
    assert own_files(tmp_path / "c") == frame_names(1)
    assert job.cached_frames() == 1

    interrupter.reset()
    events.clear()
    result = job.run(1, 3)
    assert not result.canceled and result.resumed_from == 1 and result.written == [2, 3]
    assert events == [("resume", 1, 3), ("frame", 2, 3), ("frame", 3, 3), ("done", 3, 3)]


def test_bake_without_a_scene_file(tmp_path):
    # The add-on hands meshes and a settings dict; the digest then comes from the meshes themselves.
    from conftest import box, plane
    bv, bq = box(lo=(-0.15, -0.15, 0.0), hi=(0.15, 0.15, 0.2))
    pv, pq = plane(size=1.0)
    meshes = [snowbuild.Mesh("ground", pv, quads=pq), snowbuild.Mesh("box", bv, quads=bq)]
    settings = {"voxel_size": 0.05, "radius": 0.06, "seed": 2, "frames": 1}
    result = bake.Bake(meshes, settings, tmp_path / "c").run()
    assert result.written == [0, 1] and not result.canceled
    grids, meta = snowbuild.read_vdb(str(tmp_path / "c" / "snow_0001.vdb"))
    assert meta["half_width"] == 4.0 and meta["scene_digest"].startswith("counts:")
    assert grids["surface"].volume() > grids["solid"].volume()
    with pytest.raises(bake.CacheMismatch, match="of a different scene"):
        bake.Bake(meshes[:1], settings, tmp_path / "c").run(1, 2)
    with pytest.raises(ValueError, match=r"unknown setting 'colour'"):
        bake.Bake(meshes, {"colour": 1}, tmp_path / "d")


def test_band_half_width():
    assert bake.band_half_width(0.05, 0.02) == 5.0
    assert bake.band_half_width(0.01, 0.02) == 3.0
    assert bake.band_half_width(0.08, 0.02) == 6.0


@pytest.mark.parametrize("text, frames", [("24", (1, 24)), ("1-24", (1, 24)), ("5-5", (5, 5)), ("0", (0, 0)),
                                          ("0-3", (0, 3)), (" 2-4 ", (2, 4))])
def test_frame_ranges(text, frames):
    assert bake.parse_frames(text) == frames


@pytest.mark.parametrize("text, fragment", [("x", "must be N"), ("3-1", "need 0 <= FIRST <= LAST"),
                                            ("-2", "must be N"), ("1-1000000000", "at most 1000000")])
def test_bad_frame_ranges_name_the_option(text, fragment):
    with pytest.raises(ValueError, match=fragment) as error:
        bake.parse_frames(text, "--frames")
    assert str(error.value).startswith("--frames")
