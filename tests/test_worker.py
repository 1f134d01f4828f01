"""snowbuild.worker: a bake in a process of its own, driven over a pipe as the Blender add-on drives it. The
same frames as a bake in this process, bit for bit; a cancel, an error and a dead parent each end it cleanly,
keeping the frames already on disk."""

import os
import subprocess
import sys
import time

import numpy as np
import pytest

import snowbuild
from snowbuild import bake, scene, worker

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")
SCENE = scene.load_scene(os.path.join(DATA, "box_on_plane.json"))
PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.abspath(bake.__file__)))


def sources(s):
    out = []
    for o in s.baked_objects():
        v, t, q = o.world_arrays()
        out.append((o.name, v, t if len(t) else None, q if len(q) else None, o.sticks()))
    return out


def start(directory, settings=None, estimate=None):
    process = subprocess.Popen([sys.executable] + worker.command(PACKAGE_DIR), stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE)
    worker.write_message(process.stdin, {
        "meshes": sources(SCENE), "settings": dict(settings or SCENE.settings), "directory": str(directory),
        "digest": SCENE.digest(), "threads": None, "estimate": estimate, "solid_path": None})
    return process


def messages(process):
    while True:
        message = worker.read_message(process.stdout)
        if message is None:
            return
        yield message


def test_a_bake_in_the_worker_writes_the_same_frames_as_one_in_this_process(tmp_path):
    with start(tmp_path / "worker") as process:
        said = list(messages(process))
    assert process.returncode == 0
    assert said[0][0] == "hello" and said[-1][0] == "result"
    frames = [m[1]["frame"] for m in said if m[0] == "progress" and m[1]["kind"] == "frame"]
    assert frames == [0, 1, 2, 3]
    assert said[-1][1]["written"] == [0, 1, 2, 3] and not said[-1][1]["canceled"]
    here = bake.Bake(SCENE.meshes(), SCENE.settings, tmp_path / "here", digest=SCENE.digest())
    here.run(1, 3)
    points = np.random.default_rng(7).uniform((-0.6, -0.6, -0.2), (0.6, 0.6, 0.5), (4000, 3))
    for n in range(4):
        name = f"snow_{n:04d}.vdb"  # a VDB file holds a fresh UUID: the grids are compared, not the bytes
        there, _ = snowbuild.read_vdb(str(tmp_path / "worker" / name))
        ours, _ = snowbuild.read_vdb(str(tmp_path / "here" / name))
        assert sorted(there) == sorted(ours) == ["snow", "solid", "surface"], name
        for grid in ours:
            assert there[grid].active_voxel_count == ours[grid].active_voxel_count, (name, grid)
            assert np.array_equal(there[grid].sample(points), ours[grid].sample(points)), (name, grid)


def test_the_worker_runs_at_a_lower_priority_than_its_parent(tmp_path):
    with start(tmp_path / "out") as process:
        hello = next(messages(process))
        assert hello[0] == "hello"
        assert os.getpriority(os.PRIO_PROCESS, hello[1]) - os.getpriority(os.PRIO_PROCESS, 0) == worker.NICE
        process.stdin.write(b"c")
        process.stdin.flush()
        list(messages(process))


def test_a_byte_on_stdin_cancels_within_a_second_and_keeps_finished_frames(tmp_path):
    settings = dict(SCENE.settings, frames=40)
    with start(tmp_path / "out", settings) as process:
        stream = messages(process)
        for message in stream:
            if message[0] == "progress" and message[1]["kind"] == "frame" and message[1]["frame"] == 1:
                break
        asked = time.perf_counter()
        process.stdin.write(b"c")
        process.stdin.flush()
        rest = list(stream)
        took = time.perf_counter() - asked
    result = rest[-1]
    assert result[0] == "result" and result[1]["canceled"], rest
    assert took < 1.0, f"the worker took {took:.2f} s to stop"
    kept = bake.Bake(SCENE.meshes(), settings, tmp_path / "out", digest=SCENE.digest()).cached_frames()
    assert kept == result[1]["canceled_at"] - 1 >= 1


def test_the_parent_going_away_cancels_the_bake(tmp_path):
    settings = dict(SCENE.settings, frames=40)
    with start(tmp_path / "out", settings) as process:
        stream = messages(process)
        next(m for m in stream if m[0] == "progress" and m[1]["kind"] == "frame")
        process.stdin.close()  # as when Blender quits or crashes mid-bake
        assert process.wait(timeout=5) == 0
    assert 0 <= bake.Bake(SCENE.meshes(), settings, tmp_path / "out", digest=SCENE.digest()).cached_frames() < 40


def test_an_error_is_sent_back_with_its_class_and_message(tmp_path):
    (tmp_path / "out").write_text("a file where the frames should go")
    with start(tmp_path / "out") as process:
        said = list(messages(process))
    assert process.returncode == 1
    kind, name, message, trace = said[-1]
    assert kind == "error" and name == "ValueError" and "is a file, not a directory" in message
    assert "Traceback" in trace


@pytest.mark.parametrize("data", [b"", b"\x05\x00\x00\x00ab"])
def test_a_missing_or_truncated_job_ends_the_worker_with_status_2(data):
    with subprocess.Popen([sys.executable] + worker.command(PACKAGE_DIR), stdin=subprocess.PIPE,
                          stdout=subprocess.PIPE) as process:
        out, _ = process.communicate(data, timeout=30)
    assert process.returncode == 2 and out == b""


PAUSING_PARENT = r"""
import os, signal, subprocess, sys
sys.path.insert(0, sys.argv[1])
from snowbuild import worker
import test_worker as t
process = subprocess.Popen([sys.executable] + worker.command(t.PACKAGE_DIR), stdin=subprocess.PIPE,
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
worker.write_message(process.stdin, {"meshes": t.sources(t.SCENE), "settings": dict(t.SCENE.settings, frames=40),
                                     "directory": sys.argv[2], "digest": t.SCENE.digest(), "threads": None,
                                     "estimate": None, "solid_path": None})
for message in t.messages(process):
    if message[0] == "progress" and message[1]["kind"] == "frame":
        break
process.send_signal(signal.SIGSTOP)  # as the add-on does while Blender takes in a frame
print(process.pid, flush=True)
os._exit(0)  # and dies before it sends SIGCONT
"""


def _ended(pid):
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except FileNotFoundError:
        return True


def test_a_worker_paused_by_a_parent_that_dies_wakes_and_cancels(tmp_path):
    here = os.path.dirname(os.path.abspath(__file__))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([PACKAGE_DIR, here]))
    parent = subprocess.run([sys.executable, "-c", PAUSING_PARENT, PACKAGE_DIR, str(tmp_path / "out")],
                            capture_output=True, text=True, timeout=60, env=env)
    pid = int(parent.stdout.split()[0])
    deadline = time.monotonic() + 10.0
    while not _ended(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _ended(pid), "the paused worker outlived its parent"
    settings = dict(SCENE.settings, frames=40)
    assert 0 <= bake.Bake(SCENE.meshes(), settings, tmp_path / "out", digest=SCENE.digest()).cached_frames() < 40
