"""Hardening: no frame lost or corrupted by a failed write, a second bake, a planted link or a swapped
file; a wind solve stops within a second of a cancel; one Simulation refuses a second thread.

Each case failed before the fix it covers (see the closing note of the hardening issue)."""

import collections
import json
import os
import random
import re
import resource
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import snowbuild
from snowbuild import bake, cache_files, scene

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")
SCENE = os.path.join(DATA, "box_on_plane.json")  # frame 0 is ~260 kB, later frames ~320-350 kB


def run_cli(*args, limit_bytes=None, timeout=120):
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return subprocess.run([sys.executable, "-m", "snowbuild", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, preexec_fn=limit if limit_bytes else None)


def readable_frames(directory):
    """Frames whose JSON and VDB are both there; each VDB must read back with its three grids."""
    names = set(os.listdir(directory))
    frames = sorted(int(n[5:9]) for n in names if n.endswith(".json") and n.startswith("snow_"))
    for n in frames:
        grids, _ = snowbuild.read_vdb(os.path.join(directory, f"snow_{n:04d}.vdb"))
        assert set(grids) == {"surface", "solid", "snow"}
    return frames


def test_a_file_size_limit_fails_the_bake_and_leaves_only_whole_frames(tmp_path):
    out = tmp_path / "cache"
    limited = run_cli("run", SCENE, "--out", out, limit_bytes=300_000)
    print(limited.stderr.strip())
    assert limited.returncode == 2
    assert "snow_0001.vdb" in limited.stderr and "File too large" in limited.stderr
    assert readable_frames(out) == [0]
    assert not [n for n in os.listdir(out) if ".tmp" in n or n.endswith(".lock")]
    # With the limit gone the bake resumes from the frame that was whole.
    again = run_cli("run", SCENE, "--out", out)
    assert again.returncode == 0, again.stderr
    assert "resuming after frame 0" in again.stdout
    assert readable_frames(out) == [0, 1, 2, 3]


def test_planted_links_at_temporary_names_are_never_followed(tmp_path):
    out, victim = tmp_path / "cache", tmp_path / "victim.txt"
    out.mkdir()
    victim.write_text("precious")
    pid = os.getpid()  # the bake below runs in this process, so these are its temporaries' names
    for frame in range(4):
        for kind in ("vdb", "json"):
            os.symlink(victim, out / f"snow_{frame:04d}.{kind}.tmp{pid}")
    sc = scene.load_scene(SCENE)
    result = bake.Bake.from_scene(sc, out).run(1, 3)
    assert result.written == [0, 1, 2, 3]
    assert victim.read_text() == "precious"
    assert readable_frames(out) == [0, 1, 2, 3]
    assert not any(os.path.islink(out / n) for n in os.listdir(out))
    # The engine's own writer, called directly with a link at its temporary name, does not follow it.
    target = out / "direct.vdb"
    os.symlink(victim, f"{target}.tmp{pid}")
    snowbuild.write_vdb(str(target), [snowbuild.read_vdb(str(out / "snow_0000.vdb"))[0]["solid"]])
    assert victim.read_text() == "precious" and not os.path.islink(f"{target}.tmp{pid}")


HOLD_LOCK = """
import sys, time
from snowbuild import cache_files
with cache_files.CacheLock(sys.argv[1]):
    print("held", flush=True)
    time.sleep(60)
"""


def test_a_second_bake_is_refused_with_the_holders_pid_and_a_dead_holders_lock_is_taken_over(tmp_path):
    out = tmp_path / "cache"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        second = run_cli("run", SCENE, "--out", out)
        print(second.stderr.strip())
        assert second.returncode == 2
        assert f"being written by process {holder.pid}" in second.stderr
        assert not [n for n in os.listdir(out) if n.startswith("snow_0")]
        freed = run_cli("free", out)
        assert freed.returncode == 2 and f"process {holder.pid}" in freed.stderr
    finally:
        holder.send_signal(signal.SIGKILL)  # as a crash would: no clean-up runs
        holder.wait()
        holder.stdout.close()
    third = run_cli("run", SCENE, "--out", out)
    assert third.returncode == 0, third.stderr
    assert readable_frames(out) == [0, 1, 2, 3]


@pytest.fixture()
def baked(tmp_path):
    out = tmp_path / "cache"
    proc = run_cli("run", SCENE, "--out", out, "--frames", "1-3")
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.mark.parametrize("damage", ["copy of frame 1", "one byte changed"])
def test_a_swapped_or_damaged_vdb_is_refused_naming_it_and_never_deleted(baked, damage):
    out = baked
    victim = out / "snow_0003.vdb"
    if damage == "copy of frame 1":
        shutil.copyfile(out / "snow_0001.vdb", victim)
    else:
        data = bytearray(victim.read_bytes())
        data[len(data) // 2] ^= 0xFF
        victim.write_bytes(bytes(data))
    before = victim.read_bytes()
    resumed = run_cli("run", SCENE, "--out", out, "--frames", "1-4")
    print(resumed.stderr.strip())
    assert resumed.returncode == 2
    assert "snow_0003.vdb is not the file this bake wrote for frame 3" in resumed.stderr
    assert "Move it away" in resumed.stderr
    assert victim.read_bytes() == before and not (out / "snow_0004.json").exists()
    freed = run_cli("free", out)
    assert freed.returncode == 0, freed.stderr
    kept = sorted(os.listdir(out))
    if damage == "copy of frame 1":  # another size: provably not the bake's file, so free keeps it
        assert kept == ["snow_0003.vdb"] and victim.read_bytes() == before
    else:  # same size: free goes by size alone (it must stay quick) and removes it
        assert kept == []


@pytest.mark.parametrize("planted", ["frame 1's VDB as frame 4", "a VDB of nothing as frame 5"])
def test_a_vdb_with_no_json_is_never_overwritten_unless_the_bake_wrote_it(baked, planted):
    out = baked
    if planted.endswith("frame 4"):
        victim = out / "snow_0004.vdb"
        shutil.copyfile(out / "snow_0001.vdb", victim)  # this scene, but frame 1: not a killed frame 4
    else:
        victim = out / "snow_0005.vdb"
        snowbuild.write_vdb(str(victim), [], {"made_by": "someone else"})
    before = victim.read_bytes()
    proc = run_cli("run", SCENE, "--out", out, "--frames", "1-5")
    assert proc.returncode == 2, proc.stderr
    assert f"{victim.name} is not a frame this bake wrote (there is no {victim.stem}.json for it)" in proc.stderr
    assert victim.read_bytes() == before and readable_frames(out) == [0, 1, 2, 3]


def test_a_killed_bakes_last_vdb_without_its_json_is_written_again(baked):
    out = baked
    (out / "snow_0003.json").unlink()  # killed between frame 3's VDB and its JSON
    proc = run_cli("run", SCENE, "--out", out, "--frames", "1-4")
    assert proc.returncode == 0, proc.stderr
    assert readable_frames(out) == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("planted", ["a FIFO", "a 2 GiB sparse file", "a link to /dev/zero", "notes"])
def test_a_file_under_the_next_frames_json_name_is_looked_at_in_bounded_time_and_kept(baked, planted):
    victim = baked / "snow_0004.json"
    if planted == "a FIFO":
        os.mkfifo(victim)  # opening it to read would wait for a writer forever
    elif planted == "a 2 GiB sparse file":
        with open(victim, "wb") as f:
            f.truncate(2 << 30)
    elif planted == "a link to /dev/zero":
        os.symlink("/dev/zero", victim)
    else:
        victim.write_text("my notes on frame 4\n")
    before = os.lstat(victim)
    code, peak, _out, err = run_measured(sys.executable, "-m", "snowbuild", "run", SCENE, "--out", baked,
                                         "--frames", "1-4", timeout=60)
    assert code == 2 and "Traceback" not in err, err
    assert "snow_0004.json is not a frame JSON this bake wrote, so it is left as it is" in err, err
    after = os.lstat(victim)
    assert (after.st_ino, after.st_mode, after.st_size) == (before.st_ino, before.st_mode, before.st_size)
    assert peak < 1 << 30 and bake.cached_frames(baked) == 3 and not (baked / "snow_0004.vdb").exists()


def test_the_next_bake_removes_a_killed_bakes_temporaries(baked):
    out = baked
    for name in ("snow_0004.vdb.tmp99999", "snow_0004.json.tmp99999", "snow_0002.wind.vdb.tmp1"):
        (out / name).write_bytes(b"partial")
    proc = run_cli("run", SCENE, "--out", out, "--frames", "1-4")
    assert proc.returncode == 0, proc.stderr
    assert not [n for n in os.listdir(out) if ".tmp" in n]
    assert readable_frames(out) == [0, 1, 2, 3, 4]


def test_a_failed_json_write_leaves_no_file_and_names_the_path(tmp_path, monkeypatch):
    path = str(tmp_path / "snow_0000.json")

    def full_disk(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full_disk)
    with pytest.raises(OSError, match=r"cannot write .*snow_0000\.json: No space left on device"):
        cache_files.write_json_atomic(path, {"frame": 0})
    assert os.listdir(tmp_path) == []


def test_a_failed_frame_write_stops_the_bake_with_every_frame_before_it_whole(tmp_path, monkeypatch):
    original = bake.Bake._write_frame

    def full_disk_at_frame_2(self, snap):
        if snap.frame == 2:
            raise OSError(28, "cannot write snow_0002.vdb: No space left on device")
        return original(self, snap)

    monkeypatch.setattr(bake.Bake, "_write_frame", full_disk_at_frame_2)
    out = tmp_path / "cache"
    with pytest.raises(OSError, match="No space left"):
        bake.Bake.from_scene(scene.load_scene(SCENE), out).run(1, 3)
    assert readable_frames(out) == [0, 1]
    assert bake.cached_frames(out) == 1


def slab(lo, hi, name):
    v = np.array([[x, y, z] for z in (lo[2], hi[2]) for y in (lo[1], hi[1]) for x in (lo[0], hi[0])], float)
    q = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]])
    return snowbuild.Mesh(name, v, quads=q)


def test_a_wind_solve_stops_within_a_second_of_a_cancel():
    solid = snowbuild.scan_convert([slab((-2, -2, -0.2), (2, 2, 0.0), "ground"),
                                    slab((-0.3, -0.3, 0.0), (0.3, 0.3, 1.0), "tower")], 0.05, half_width=3)
    s = snowbuild.BuildupSettings()
    s.wind_speed, s.wind_resolution, s.wind_tolerance, s.wind_max_iterations = 3.0, 96, 1e-4, 1000
    field = snowbuild.WindField(solid, s)
    interrupter = snowbuild.Interrupter()
    outcome = {}

    def solve():
        try:
            field.solve(interrupter)
            outcome["result"] = "finished"
        except snowbuild.Cancelled:
            outcome["result"] = "canceled"
        outcome["at"] = time.perf_counter()

    worker = threading.Thread(target=solve)
    worker.start()
    time.sleep(1.0)
    asked = time.perf_counter()
    interrupter.cancel()
    worker.join(30)
    print(f"wind solve at 96 cells: {outcome.get('result')} {outcome.get('at', 0) - asked:.3f} s after the cancel")
    assert outcome.get("result") == "canceled"
    assert outcome["at"] - asked < 1.0


def test_one_simulation_refuses_a_second_thread():
    solid = snowbuild.scan_convert([slab((-0.5, -0.5, -0.2), (0.5, 0.5, 0.0), "ground")], 0.025, half_width=4)
    s = snowbuild.BuildupSettings()
    s.radius, s.snowfall = 0.05, 0.05
    sim = snowbuild.Simulation(solid, s)
    errors, barrier = [], threading.Barrier(2)

    def frame():
        barrier.wait()
        try:
            sim.run_frame()
        except RuntimeError as error:
            errors.append(str(error))

    threads = [threading.Thread(target=frame) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    # Either the second call was refused, or (rarely) the first had finished before it began.
    assert sim.frame == 2 - len(errors)
    assert all("already running a frame in another thread" in e for e in errors)
    assert refused_mid_frame(sim, sim.run_frame, "already running a frame") >= 1


def refused_mid_frame(sim, call, message, tries=5):
    """How many of ``tries`` calls of ``call``, each made 2 ms into a frame of ``sim`` running in another
    thread, raised a RuntimeError (whose text must hold ``message``): over several, the overlap is certain
    at least once."""
    refused = 0
    for _ in range(tries):
        started = threading.Event()

        def frame():
            started.set()
            sim.run_frame()

        t = threading.Thread(target=frame)
        t.start()
        started.wait()
        time.sleep(0.002)
        try:
            call()
        except RuntimeError as error:
            assert message in str(error)
            refused += 1
        t.join()
    return refused


def test_the_surface_is_refused_while_a_frame_writes_it_and_a_held_one_never_changes():
    # A frame runs on phi_D itself when nothing holds sim.surface; meanwhile reading it from another thread
    # is refused with a RuntimeError, never handed out half written. Held, it is never changed.
    solid = snowbuild.scan_convert([slab((-0.5, -0.5, -0.2), (0.5, 0.5, 0.0), "ground")], 0.025, half_width=4)
    s = snowbuild.BuildupSettings()
    s.radius, s.snowfall = 0.05, 0.05
    sim = snowbuild.Simulation(solid, s)
    pts = np.random.default_rng(3).uniform([-0.5, -0.5, -0.1], [0.5, 0.5, 0.2], size=(5000, 3))
    held = sim.surface
    before = held.sample(pts)
    sim.run_frame()
    assert np.array_equal(held.sample(pts), before) and not np.array_equal(sim.surface.sample(pts), before)
    del held
    assert refused_mid_frame(sim, sim.snow_layer, "being written by a frame running in another thread") >= 1
    assert sim.frame == 6
    assert sim.surface.active_voxel_count > 0


def test_wind_velocity_at_a_nan_point_is_a_value_error():
    solid = snowbuild.scan_convert([slab((-1, -1, -0.2), (1, 1, 0.0), "ground")], 0.1, half_width=3)
    s = snowbuild.BuildupSettings()
    s.wind_speed, s.wind_resolution = 1.0, 16
    field = snowbuild.WindField(solid, s)
    field.solve()
    with pytest.raises(ValueError, match="row 1 has a NaN or infinite coordinate"):
        field.velocity([[0, 0, 1], [np.nan, 0, 0]])


# ---- bad input: a clear message (exit 2), never a traceback -----------------------------------------------

BAD_SCENES = [
    ("lone surrogate in a name", '{"objects": [{"name": "a\\udc80", "primitive": "box"}]}', "not valid text"),
    ("matrix scale 1e300", '{"objects": [{"name": "a", "primitive": "box", "matrix": '
     '[[1e300,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}', "beyond the 1e+09"),
    ("1e300 as an integer", '{"objects": [{"name": "a", "primitive": "box"}], "settings": {"seed": 1e300}}',
     "'seed' is 1e+300 but"),
    ("36-digit integer", '{"objects": [{"name": "a", "primitive": "box"}], "settings": {"buffer_size": '
     '100000000000000000000000000000000000}}', "'buffer_size' is 1e+35 but"),
    ("duplicate keys", '{"objects": [{"name": "a", "primitive": "box"}], "settings": {"seed": 1, "seed": 2}}',
     "given twice"),
    ("radius 200", '{"objects": [{"name": "a", "primitive": "box"}], "settings": {"radius": 200}}',
     "'radius' is 200.0 but must be on"),
    ("max_steps 1", '{"objects": [{"name": "a", "primitive": "box"}], "settings": {"max_steps": 1}}',
     "'max_steps' is 1 but must be on"),
]


@pytest.mark.parametrize("case, text, fragment", BAD_SCENES, ids=[c[0] for c in BAD_SCENES])
def test_bad_scene_files_are_refused_by_check_before_any_work(tmp_path, case, text, fragment):
    path = tmp_path / "scene.json"
    path.write_text(text)
    proc = run_cli("check", path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert fragment in proc.stderr, proc.stderr
    assert len(proc.stderr) < 600


BAD_MESHES = [
    ("degenerate only", "flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", "has no area"),
    ("OFF with more faces than its header", "few.off",
     "OFF\n4 1 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n3 0 1 3\n3 0 2 3\n3 1 2 3\n", "more data lines follow"),
    ("a directory", "adir.obj", None, "not a regular file"),
]


@pytest.mark.parametrize("case, name, text, fragment", BAD_MESHES, ids=[c[0] for c in BAD_MESHES])
def test_bad_mesh_files_are_refused_naming_them(tmp_path, case, name, text, fragment):
    if text is None:
        (tmp_path / name).mkdir()
    else:
        (tmp_path / name).write_text(text)
    (tmp_path / "scene.json").write_text(f'{{"objects": [{{"name": "thing", "mesh": "{name}"}}]}}')
    proc = run_cli("run", tmp_path / "scene.json", "--out", tmp_path / "out")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert fragment in proc.stderr and ("'thing'" in proc.stderr or name in proc.stderr), proc.stderr


@pytest.mark.parametrize("name, size, fragment", [
    ("zeros.off", 300 << 20, "over the 8 GiB memory budget"),  # sparse: refused before it is read
    ("zeros.obj", 1 << 20, "is NUL: this is not a text mesh file"),
    ("zeros.ply", 1 << 20, "PLY"),
])
def test_a_huge_or_binary_text_mesh_is_refused_in_bounded_memory(tmp_path, name, size, fragment):
    with open(tmp_path / name, "wb") as f:
        f.truncate(size)  # all NUL bytes
    (tmp_path / "scene.json").write_text(f'{{"objects": [{{"name": "thing", "mesh": "{name}"}}]}}')
    script = ("import resource, subprocess, sys\n"
              "p = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
              "print(p.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
              "sys.stderr.write(p.stderr)\n")
    proc = subprocess.run([sys.executable, "-c", script, sys.executable, "-m", "snowbuild", "run",
                           str(tmp_path / "scene.json"), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, env=dict(os.environ), timeout=120)
    code, peak_kib = map(int, proc.stdout.split())
    assert code == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert fragment in proc.stderr and name in proc.stderr and len(proc.stderr) < 600, proc.stderr
    assert peak_kib < 400 << 10  # the 256 MB file of NUL bytes took 5.4 GB before


def test_out_that_is_a_file_says_so(tmp_path):
    (tmp_path / "afile").write_text("mine")
    proc = run_cli("run", SCENE, "--out", tmp_path / "afile")
    assert proc.returncode == 2 and "is a file, not a directory" in proc.stderr
    assert (tmp_path / "afile").read_text() == "mine"


FUZZ = r"""
import os, random, resource, sys
resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))
from snowbuild import scene
seeds, work, count = sys.argv[1], sys.argv[2], int(sys.argv[3])
rng = random.Random(20261215)
inputs = {n: open(os.path.join(seeds, n), "rb").read() for n in sorted(os.listdir(seeds))}
def mutate(data):
    data = bytearray(data)
    for _ in range(rng.randint(1, 8)):
        op, i = rng.random(), rng.randrange(max(1, len(data)))
        if op < 0.3 and data:
            data[i] = rng.randrange(256)
        elif op < 0.5:
            data[i:i] = rng.choice([b"-", b"9" * rng.randint(1, 40), b"nan", b"\x00", b"\n", b"1e308", b" -1"])
        elif op < 0.7 and data:
            del data[i:i + rng.randint(1, 16)]
        elif op < 0.85:
            data = data[:i]
        else:
            data[i:i] = data[i:i + rng.randint(1, 64)]
    return bytes(data)
outcomes = {"ok": 0, "refused": 0}
for k in range(count):
    name = rng.choice(sorted(inputs))
    ext = os.path.splitext(name)[1]
    mesh = os.path.join(work, "mesh" + ext) if ext != ".json" else None
    if mesh:
        open(mesh, "wb").write(mutate(inputs[name]))
        text = ('{"objects": [{"name": "m", "mesh": "mesh%s"}], "settings": {"voxel_size": 0.05}}' % ext).encode()
    else:
        text = mutate(inputs[name])
    open(os.path.join(work, "scene.json"), "wb").write(text)
    try:
        sc = scene.load_scene(os.path.join(work, "scene.json"))
        sc.meshes()
        outcomes["ok"] += 1
    except (ValueError, OSError) as error:
        assert len(str(error)) < 2000, f"case {k}: a message of {len(str(error))} characters"
        outcomes["refused"] += 1
print(outcomes)
"""


def test_fuzzed_scene_and_mesh_files_end_in_a_scene_or_a_clear_error(tmp_path):
    seeds, work = tmp_path / "seeds", tmp_path / "work"
    seeds.mkdir()
    work.mkdir()
    shutil.copyfile(os.path.join(DATA, "pyramid.off"), seeds / "pyramid.off")
    shutil.copyfile(SCENE, seeds / "scene.json")
    v, _, q = scene.box_mesh(1.0, 1.0, 1.0)
    (seeds / "box.obj").write_text("".join(f"v {x} {y} {z}\n" for x, y, z in v) +
                                   "".join("f " + " ".join(str(i + 1) for i in f) + "\n" for f in q))
    (seeds / "box.ply").write_text("ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\n"
                                   "property float z\nelement face 6\nproperty list uchar int vertex_indices\n"
                                   "end_header\n" + "".join(f"{x} {y} {z}\n" for x, y, z in v) +
                                   "".join("4 " + " ".join(map(str, f)) + "\n" for f in q))
    before = set(os.listdir(tmp_path))
    proc = subprocess.run([sys.executable, "-c", FUZZ, str(seeds), str(work), "2000"], capture_output=True,
                          text=True, timeout=600)
    print(proc.stdout.strip())
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    outcomes = eval(proc.stdout.strip().splitlines()[-1])  # noqa: S307 (our own child's dict)
    assert outcomes["ok"] + outcomes["refused"] == 2000 and outcomes["refused"] > 500
    assert set(os.listdir(tmp_path)) == before and sorted(os.listdir(work)) == ["mesh.obj", "mesh.off",
                                                                              "mesh.ply", "scene.json"]


# ---- memory and time: refused with the estimate before they are spent --------------------------------------

@pytest.mark.parametrize("case, objects, settings, fragment", [
    ("a 100 m package radius on a tiny scene", '[{"name": "crate", "primitive": "box", "size": 0.3}]',
     '{"radius": 100, "voxel_size": 0.04}', "over the memory budget"),
    ("objects 3000 km apart", '[{"name": "ground", "primitive": "plane", "size": 1}, {"name": "crate", '
     '"primitive": "box", "size": 0.3, "matrix": [[1,0,0,3e6],[0,1,0,0],[0,0,1,0.2],[0,0,0,1]]}]',
     '{"voxel_size": 0.04, "radius": 0.05}', "snow packages"),
])
def test_runaway_scenes_are_refused_with_the_estimate(tmp_path, case, objects, settings, fragment):
    path = tmp_path / "scene.json"
    path.write_text(f'{{"objects": {objects}, "settings": {settings}}}')
    started = time.perf_counter()
    proc = run_cli("run", path, "--out", tmp_path / "out", "--frames", "1")
    seconds = time.perf_counter() - started
    print(f"{case}: exit {proc.returncode} after {seconds:.1f} s: {proc.stderr.strip()}")
    assert proc.returncode == 2 and fragment in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("radius", [1.0, 1.08, 1.5, 2.0])
def test_a_band_of_the_required_width_is_accepted_despite_float_rounding(radius):
    dx = 0.04
    solid = snowbuild.scan_convert([slab((-0.2, -0.2, -0.2), (0.2, 0.2, 0.0), "crate")], dx,
                                   half_width=snowbuild.required_half_width(radius, dx))
    s = snowbuild.BuildupSettings()
    s.radius = radius
    assert snowbuild.Simulation(solid, s).frame == 0


def test_a_huge_unsigned_index_is_reported_as_it_is():
    with pytest.raises(ValueError, match="has index 9223372036854775808, outside the vertex array"):
        snowbuild.Mesh("m", np.zeros((3, 3)), np.array([[0, 1, 2**63]], dtype=np.uint64))


# ---- a VDB this bake did not just write: refused in bounded memory, never read on -------------------------

STRAIGHT_LAST = 10  # frames 1..10 of the tiny scene: a run writes a frame every ~0.1 s


@pytest.fixture(scope="module")
def straight_bake(tmp_path_factory):
    """Frames 0..STRAIGHT_LAST baked in one uninterrupted run."""
    out = tmp_path_factory.mktemp("straight") / "cache"
    proc = run_cli("run", SCENE, "--out", out, "--frames", f"1-{STRAIGHT_LAST}")
    assert proc.returncode == 0, proc.stderr
    return out


GridParts = collections.namedtuple("GridParts", "name at grid block end end_field")


def vdb_layout(data):
    """Where the parts of a VDB file's bytes lie (format 222 on, as OpenVDB 10 writes it): (offset of the end
    of the file metadata, [GridParts: name, offsets of its descriptor, grid, blocks, end, and of its
    descriptor's end position field]), read here independently of OpenVDB."""
    pos = 8 + 4 + 8 + 1 + 36  # magic, format, library version, grid-offsets flag, UUID

    def take(fmt):
        nonlocal pos
        value = struct.unpack_from(fmt, data, pos)
        pos += struct.calcsize(fmt)
        return value[0]

    def string():
        nonlocal pos
        n = take("<I")
        pos += n
        return data[pos - n:pos].decode("latin-1")

    for _ in range(take("<I")):
        string(), string()
        size = take("<I")  # not "pos += take(...)": that adds to pos as it was before the take
        pos += size
    metadata_end, grids = pos, []
    for _ in range(take("<i")):
        at = pos
        name = string()
        string(), string()  # type, instance parent
        grid, block, end = take("<q"), take("<q"), take("<q")
        grids.append(GridParts(name, at, grid, block, end, pos - 8))
        pos = end
    return metadata_end, grids


def grid_bytes(path):
    """{grid name: the bytes of its metadata, transform, topology and values}: equal exactly when the grids
    are bit-identical (a file's own header, UUID and timings left out)."""
    with open(path, "rb") as f:
        data = f.read()
    return {g.name: data[g.grid:g.end] for g in vdb_layout(data)[1]}


def cut_points(data):
    """Where a full disk could have cut a frame: in the header, in the file metadata, in a grid descriptor,
    in each grid's metadata, topology and values, and one byte short."""
    metadata_end, grids = vdb_layout(data)
    cuts = {0, 30, 200, metadata_end // 2, metadata_end + 10, len(data) - 1}
    for g in grids:
        cuts |= {g.at + 6, g.grid + 40, (g.grid + g.block) // 2, (g.block + g.end) // 2}
    return sorted(cuts)


BOUNDED_READS = r"""
import json, os, sys, traceback
import snowbuild
source, work = sys.argv[1], sys.argv[2]
data = open(source, "rb").read()
outcomes = []
def attempt(path, read):
    try:
        read(path)
        return "read"
    except (OSError, RuntimeError) as error:
        return str(error)
    except BaseException:
        return "TRACEBACK " + traceback.format_exc()
for cut in map(int, sys.argv[3].split(",")):
    path = os.path.join(work, f"cut_{cut}.vdb")
    with open(path, "wb") as f:
        f.write(data[:cut])
    outcomes.append([cut, attempt(path, snowbuild.read_vdb), attempt(path, snowbuild.read_vdb_metadata)])
for name in sys.argv[4:]:
    path = os.path.join(work, name)
    outcomes.append([name, attempt(path, snowbuild.read_vdb), attempt(path, snowbuild.read_vdb_metadata)])
print(json.dumps(outcomes))
"""

PEAK_RSS = ("import resource, subprocess, sys\n"
            "p = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
            "print(p.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
            "sys.stdout.write(p.stdout)\n"
            "sys.stderr.write(p.stderr)\n")


def run_measured(*command, timeout=300):
    """Run ``command`` as the only child of a fresh interpreter: (exit code, its peak RSS in bytes, stdout,
    stderr). RUSAGE_CHILDREN of this process would count every earlier test's children too."""
    proc = subprocess.run([sys.executable, "-c", PEAK_RSS, *map(str, command)], capture_output=True, text=True,
                          timeout=timeout, env=dict(os.environ))
    head, _, out = proc.stdout.partition("\n")
    code, peak_kib = map(int, head.split())
    return code, peak_kib << 10, out, proc.stderr


def test_a_truncated_or_lying_vdb_is_refused_at_once_naming_it(straight_bake, tmp_path):
    source = straight_bake / "snow_0003.vdb"
    data = source.read_bytes()
    cuts = cut_points(data)
    metadata_end, grids = vdb_layout(data)
    # Whole files that lie: a grid descriptor claiming a terabyte of file, a grid claiming a terabyte of memory.
    claims_bytes = bytearray(data)
    struct.pack_into("<q", claims_bytes, grids[-1].end_field, 1 << 40)
    (tmp_path / "claims_a_terabyte_of_file.vdb").write_bytes(bytes(claims_bytes))
    claims_memory = bytearray(data)
    key = data.index(b"file_mem_bytes")
    struct.pack_into("<q", claims_memory, key + len("file_mem_bytes") + 4 + len("int64") + 4, 1 << 40)
    (tmp_path / "claims_a_terabyte_of_memory.vdb").write_bytes(bytes(claims_memory))
    lies = ["claims_a_terabyte_of_file.vdb", "claims_a_terabyte_of_memory.vdb"]

    code, peak, out, err = run_measured(sys.executable, "-c", BOUNDED_READS, source, tmp_path,
                                        ",".join(map(str, cuts)), *lies)
    assert code == 0 and "Traceback" not in err, err[-2000:]
    outcomes = json.loads(out)
    print(f"{len(cuts)} cuts of a {len(data)}-byte frame (metadata ends at {metadata_end}, grids at "
          f"{[g.grid for g in grids]}) and {len(lies)} lying files: peak RSS {peak / 2**20:.0f} MiB")
    for what, full, meta in outcomes:
        print(f"  {what}: {full[:160]}")
        assert "TRACEBACK" not in full + meta, full + meta
        assert full != "read" and meta != "read" or what == "claims_a_terabyte_of_memory.vdb", (what, full, meta)
        named = f"cut_{what}.vdb" if isinstance(what, int) else what
        assert named in full and "move it away" in full and len(full) < 400, full
    by_name = {o[0]: o for o in outcomes}
    assert f"{len(data) - 1} bytes, its contents claim {len(data)}" in by_name[len(data) - 1][1]
    assert f"{len(data)} bytes, its contents claim {(1 << 40)}" in by_name[lies[0]][1]
    assert "claim about 1024.00 GiB, over the memory budget of 8.00 GiB" in by_name[lies[1]][1]
    assert by_name[lies[1]][2] == "read"  # its header and positions are whole: the metadata alone reads
    assert peak < 1 << 30  # a cut inside the file metadata took 8.5 GB and 62 s before
    assert source.read_bytes() == data


@pytest.mark.parametrize("where", ["file metadata", "first grid's values", "last byte"])
def test_a_truncated_vdb_under_the_next_frames_name_stops_the_bake_naming_it(straight_bake, tmp_path, where):
    """A disk-full copy of frame 4 put where the next frame goes: the bake reads its metadata (to see whether
    a killed bake left it) in bounded memory, refuses it with its name and leaves every file as it was. (A
    killed bake never leaves a cut file under a frame's name: it renames only a whole, read-back file.)"""
    out = tmp_path / "cache"
    out.mkdir()
    for n in range(4):
        for ext in ("vdb", "json"):
            shutil.copyfile(straight_bake / f"snow_{n:04d}.{ext}", out / f"snow_{n:04d}.{ext}")
    data = (straight_bake / "snow_0004.vdb").read_bytes()
    metadata_end, grids = vdb_layout(data)
    cut = {"file metadata": metadata_end // 2, "first grid's values": (grids[0].block + grids[0].end) // 2,
           "last byte": len(data) - 1}[where]
    (out / "snow_0004.vdb").write_bytes(data[:cut])
    before = {n: (out / n).read_bytes() for n in os.listdir(out)}
    code, peak, _out, err = run_measured(sys.executable, "-m", "snowbuild", "run", SCENE, "--out", out,
                                         "--frames", "1-5")
    print(f"cut at {cut} of {len(data)} ({where}): exit {code}, peak RSS {peak / 2**20:.0f} MiB: {err.strip()}")
    assert code == 2 and "Traceback" not in err, err
    assert "snow_0004.vdb is not a frame this bake wrote" in err and "move it away" in err
    assert f"(it is truncated or not a Snow Buildup frame: {cut} bytes, its contents claim" in err
    assert peak < 1 << 30
    assert {n: (out / n).read_bytes() for n in os.listdir(out)} == before


# ---- wind: a resume from any frame -------------------------------------------------------------------------

# A coarse wind (16 cells) keeps its frames as quick as still air's while every frame writes a wind.vdb too.
WIND = ("--wind-speed", "1.5", "--wind-resolution", "16")


def test_a_wind_bake_stopped_after_frame_0_resumes_to_the_same_grids(tmp_path):
    """Frame 0 is written before the first wind solve, so it has no wind.vdb: a resume from it once refused
    ("snow_0000.wind.vdb is missing"), so a wind bake canceled or killed in frame 1 could never go on."""
    out, straight = tmp_path / "cache", tmp_path / "straight"
    assert run_cli("run", SCENE, "--out", out, "--frames", "0", *WIND).returncode == 0
    resumed = run_cli("run", SCENE, "--out", out, "--frames", "1-2", *WIND)
    assert resumed.returncode == 0, resumed.stderr
    assert "resuming after frame 0" in resumed.stdout
    assert run_cli("run", SCENE, "--out", straight, "--frames", "1-2", *WIND).returncode == 0
    for name in ("snow_0001.vdb", "snow_0001.wind.vdb", "snow_0002.vdb", "snow_0002.wind.vdb"):
        assert grid_bytes(out / name) == grid_bytes(straight / name), name


# ---- SIGKILL at any moment of a bake: only whole frames, and a resume gives the same grids --------------

# Chains of up to KILLS_PER_CHAIN kills, each resumed by the next run, until KILLS_WANTED kills in all: a
# run that finishes before its kill ends its chain (runs after it only resume at the last frame), so how
# many chains that takes follows how fast the engine is, not the test (at most MAX_KILL_RUNS runs).
KILLS_WANTED, KILLS_PER_CHAIN, MAX_KILL_RUNS = 20, 5, 60
FRAME_NAME = re.compile(r"^snow_(\d{4})\.(json|vdb)$")


def kill_while_writing(proc, out, mode, rng):
    """SIGKILL ``proc``: after a delay, or the moment the temporary of one of its VDBs or JSONs appears
    (after skipping a few, so that the kills spread over the frames)."""
    started = time.monotonic()
    if mode == "delay":
        time.sleep(rng.uniform(0.05, 1.2))
    else:
        suffix, skip, seen = (".vdb.tmp" if mode == "vdb" else ".json.tmp"), rng.randint(0, 3), set()
        while proc.poll() is None and time.monotonic() - started < 20:
            time.sleep(0.0002)  # a temporary lives for a write, an fsync and a read-back: milliseconds
            try:
                new = {n for n in os.listdir(out) if suffix in n} - seen
            except FileNotFoundError:  # the bake has not made its directory yet
                continue
            if new and not skip:
                break
            skip -= bool(new)
            seen |= new
    proc.send_signal(signal.SIGKILL)
    proc.wait()


def check_whole_frames(out):
    """What a killed bake must leave: every frame with a JSON has the VDB its JSON binds (size and SHA-256),
    which reads back with its grids; the JSONs are frames 0..k; nothing but frame files, their temporaries
    and the lock. Returns (k, temporaries left, frames with a VDB and no JSON)."""
    names = os.listdir(out) if os.path.isdir(out) else []
    jsons = sorted(int(m.group(1)) for m in map(FRAME_NAME.match, names) if m and m.group(2) == "json")
    assert jsons == list(range(len(jsons))), jsons
    for n in jsons:
        with open(out / f"snow_{n:04d}.json") as f:
            frame = json.load(f)
        assert frame["frame"] == n and "vdb" in frame["files"] and set(frame["files"]) <= {"vdb", "wind.vdb"}
        for kind, binding in frame["files"].items():
            assert cache_files.binding_differs(str(out / f"snow_{n:04d}.{kind}"), binding) == "", (n, kind)
        grids, meta = snowbuild.read_vdb(str(out / f"snow_{n:04d}.vdb"))
        assert set(grids) == {"surface", "solid", "snow"} and meta["frame"] == n
    assert all(bake._OWN_FILE.match(n) or n == cache_files.LOCK_NAME for n in names), names
    vdb_only = sorted(int(m.group(1)) for m in map(FRAME_NAME.match, names)
                      if m and m.group(2) == "vdb" and int(m.group(1)) not in jsons)
    assert vdb_only in ([], [len(jsons)]), vdb_only  # only the frame being written when it was killed
    return len(jsons) - 1, [n for n in names if ".tmp" in n], vdb_only


def untimed(statistics):
    return {k: v for k, v in statistics.items() if not k.startswith("time_")}


def test_a_bake_killed_at_any_moment_leaves_whole_frames_and_resumes_to_the_same_grids(straight_bake, tmp_path):
    wind_bake = tmp_path / "straight_wind"
    proc = run_cli("run", SCENE, "--out", wind_bake, "--frames", f"1-{STRAIGHT_LAST}", *WIND)
    assert proc.returncode == 0, proc.stderr
    rng = random.Random(20261215)
    counts, reached = collections.Counter(), []
    chain = 0
    while counts["kills"] < KILLS_WANTED and counts["runs"] < MAX_KILL_RUNS:
        out, extra, straight_dir = tmp_path / f"cache{chain}", WIND if chain % 2 else (), \
            wind_bake if chain % 2 else straight_bake
        command = [sys.executable, "-m", "snowbuild", "run", SCENE, "--out", str(out), "--frames",
                   f"1-{STRAIGHT_LAST}", *extra]
        for _ in range(KILLS_PER_CHAIN):
            mode = rng.choice(["delay", "vdb", "vdb", "json"])  # ".vdb.tmp" is a wind.vdb's too
            proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            kill_while_writing(proc, out, mode, rng)
            stdout, stderr = proc.communicate()
            assert "Traceback" not in stderr, stderr
            counts["runs"] += 1
            counts["resumed"] += "resuming after frame" in stdout
            if proc.returncode == 0:
                counts["finished before the kill"] += 1
                break
            assert proc.returncode == -signal.SIGKILL, stderr
            k, temporaries, vdb_only = check_whole_frames(out)
            counts["kills"] += 1
            counts["mid-write (a temporary left)"] += bool(temporaries)
            counts["  in a frame VDB"] += any(re.search(r"\d\.vdb\.tmp", n) for n in temporaries)
            counts["  in a wind.vdb"] += any(".wind.vdb.tmp" in n for n in temporaries)
            counts["  in a JSON"] += any(".json.tmp" in n for n in temporaries)
            counts["between a VDB and its JSON"] += bool(vdb_only)
            counts["before frame 0 was whole"] += k < 0
            reached.append(k)
        final = subprocess.run(command, capture_output=True, text=True, timeout=120)
        assert final.returncode == 0, final.stderr
        counts["resumed"] += "resuming after frame" in final.stdout
        assert sorted(os.listdir(out)) == sorted(os.listdir(straight_dir)), "temporaries or the lock left"
        for n in range(STRAIGHT_LAST + 1):
            resumed, straight = (d / f"snow_{n:04d}" for d in (out, straight_dir))
            assert grid_bytes(f"{resumed}.vdb") == grid_bytes(f"{straight}.vdb"), f"frame {n} differs"
            if extra and n:
                assert grid_bytes(f"{resumed}.wind.vdb") == grid_bytes(f"{straight}.wind.vdb"), f"wind {n} differs"
            with open(f"{resumed}.json") as a, open(f"{straight}.json") as b:
                assert untimed(json.load(a)["statistics"]) == untimed(json.load(b)["statistics"]), n
        chain += 1
    print(dict(counts), "last whole frame at each kill:", reached)
    assert counts["kills"] >= KILLS_WANTED and counts["mid-write (a temporary left)"] >= 5
    assert counts["resumed"] >= 6
