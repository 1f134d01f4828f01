"""The modal bake's engine runs in a process of its own (snowbuild.worker, at a lower priority), so it can
neither freeze nor crash Blender: its frames are those of a bake inside Blender; a worker killed mid-bake
ends the bake with an error that says so, Blender carries on, the frames on disk stay and Resume finishes
them; a worker started ahead of its job (while the operator estimates) takes the next bake, and one never
given a job exits; where no interpreter can run the worker, the bake runs in a thread instead."""

import os
import shutil
import signal
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

_support.setup_paths()

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import snow_buildup  # noqa: E402
from _support import check  # noqa: E402
from snow_buildup import bake_job, bake_process, baking, native  # noqa: E402

DX = 0.06
FRAMES = 4
TMP = tempfile.mkdtemp(prefix="snow_process_")


def _started(directory, frames=FRAMES, resume=False):
    _support.configure(directory, voxel_size=DX, frame_end=frames)
    job, _ = baking.prepare(bpy.context, resume=resume)
    pids = []
    bake_job.observers.append(lambda j, progress: pids.append(j.worker_pid))
    job.start()
    return job, pids


def _finished(job):
    check(job.wait(120), "the bake did not end within 120 s")
    bake_job.observers.clear()
    return job


def _grids(directory, frame):
    return native.load().read_vdb(os.path.join(directory, f"snow_{frame:04d}.vdb"))[0]


def test_the_bake_runs_in_another_process_and_writes_the_frames_of_one_inside_blender():
    _support.snow_scene()
    process_dir, inside_dir = os.path.join(TMP, "process"), os.path.join(TMP, "inside")
    job, pids = _started(process_dir)
    _finished(job)
    check(job.succeeded, f"{job.outcome()}")
    check(pids and all(p is not None and p != os.getpid() for p in pids), f"worker pids {set(pids)}")
    _support.configure(inside_dir, voxel_size=DX, frame_end=FRAMES)
    check(bpy.ops.snow_buildup.accumulate() == {"FINISHED"}, "the bake inside Blender")  # execute(): this thread
    points = np.random.default_rng(3).uniform((-0.8, -0.8, -0.2), (0.8, 0.8, 0.9), (5000, 3))
    for name in ("surface", "snow"):
        a, b = _grids(process_dir, FRAMES)[name], _grids(inside_dir, FRAMES)[name]
        check(np.array_equal(a.sample(points), b.sample(points)), f"frame {FRAMES} '{name}' differs")
    print(f"     worker pid {pids[0]} (Blender {os.getpid()}): frames 0-{FRAMES} the same as Blender's own bake")


def test_a_killed_worker_fails_the_bake_keeps_its_frames_and_resume_finishes():
    directory = os.path.join(TMP, "killed")
    bpy.ops.snow_buildup.free()
    job, pids = _started(directory, frames=40)

    def kill_after_frame_2(j, progress):
        if progress.kind == "frame" and progress.frame == 2:
            os.kill(j.worker_pid, signal.SIGKILL)
    bake_job.observers.append(kill_after_frame_2)
    _finished(job)
    level, text = job.outcome()
    check(level == "ERROR" and "killed by signal 9" in text and "Resume" in text, f"{level}: {text}")
    info = baking.cache_info(bpy.context.scene)
    check(2 <= info.last_frame < 40 and info.resumable, f"after the kill: {info}")
    print(f"     {text}")
    bpy.context.scene.snow_buildup.frame_end = info.last_frame + 2
    job, _ = _started(directory, frames=info.last_frame + 2, resume=True)
    _finished(job)
    check(job.succeeded and baking.cache_info(bpy.context.scene).complete, f"resume: {job.outcome()}")


def test_a_prestarted_worker_takes_the_next_job_and_one_never_given_a_job_exits():
    # Discarded (a dialog dismissed): the worker sees its stdin close and exits, reaped by the add-on.
    bake_process.prestart()
    spare = bake_process._spare[1]._process
    bake_process.discard_prestarted()
    check(bake_process._spare is None, "a discarded worker is still on offer")
    for _ in range(100):
        if spare.poll() is not None:
            break
        time.sleep(0.05)
    check(spare.poll() == 2, f"a worker never given a job: {spare.poll()} (2: it saw no job)")
    # Taken: the next bake runs in the process prestart() started, not in one of its own.
    directory = os.path.join(TMP, "prestarted")
    bpy.ops.snow_buildup.free()
    bake_process.prestart()
    pid = bake_process._spare[1]._process.pid
    job, pids = _started(directory)
    _finished(job)
    check(job.succeeded and set(pids) == {pid}, f"{job.outcome()}: worker pids {set(pids)}, prestarted {pid}")
    check(bake_process._spare is None, "the prestarted worker is still on offer after its bake")


def test_without_a_usable_interpreter_the_bake_runs_in_a_thread():
    directory = os.path.join(TMP, "thread")
    original = bake_process.interpreters
    bake_process.interpreters = lambda: ["/bin/false"]
    try:
        job, pids = _started(directory)
        _finished(job)
    finally:
        bake_process.interpreters = original
    check(job.succeeded and set(pids) == {None}, f"{job.outcome()}, worker pids {set(pids)}")
    check(baking.cache_info(bpy.context.scene).complete, "frames")


try:
    snow_buildup.register()
    _support.run(test_the_bake_runs_in_another_process_and_writes_the_frames_of_one_inside_blender,
                 test_a_killed_worker_fails_the_bake_keeps_its_frames_and_resume_finishes,
                 test_a_prestarted_worker_takes_the_next_job_and_one_never_given_a_job_exits,
                 test_without_a_usable_interpreter_the_bake_runs_in_a_thread)
finally:
    shutil.rmtree(TMP, ignore_errors=True)
