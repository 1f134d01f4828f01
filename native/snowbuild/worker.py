"""Run one snowbuild.bake.Bake in a process of its own, driven over a pipe: what an interactive front end (the
Blender add-on) uses so that the bake can neither freeze nor crash it.

Why a process and not a thread: the bake keeps every core busy, and Blender's redraws, which a software
renderer does on the CPU, then took three times as long (a median main-loop gap of 0.19 s against 0.06 s on the
demo scene in Xvfb). A thread cannot be given a lower priority alone (the engine's TBB workers are Blender's
too, and an unprivileged thread can never raise its priority back); a process can: it runs at nice
``NICE`` and takes only what the UI leaves. A crash of the engine (an out-of-memory kill, say) also ends
this process and not the host, and its memory goes back to the system when it exits.

Protocol (``serve()``, started as ``command()`` says): the parent writes one message, the job: {"meshes":
[(name, vertices, triangles, quads, sticks), ...] (NumPy arrays or None), "settings", "directory",
"digest", "threads", "estimate": a BakeEstimate's fields, True (make one) or None, "solid_path": a VDB
file holding the estimate's level set (deleted once read) or None}. Then any byte on stdin cancels the
bake, and so does end of file (the parent has gone). This process answers with messages ("hello", pid),
("estimate", fields), ("progress", fields), ("percent", n) while the scan conversion runs, then one of
("result", fields) or ("error", type name, message, traceback). A message is a 4-byte little-endian
length and a pickle of plain values (no class of this package, which the parent may import under another
name). The messages go out on the file descriptor that was stdout; stdout itself is pointed at stderr, so
a stray print cannot corrupt them.
"""

import dataclasses
import io
import os
import pickle
import struct
import threading
import traceback

NICE = 10  # the usual increment for background work (nice(1)'s default)
PERCENT_INTERVAL = 0.1  # s between scan-conversion percentages


def write_message(stream, message):
    """One message on a binary stream (see the module's doc)."""
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(struct.pack("<I", len(data)) + data)
    stream.flush()


def read_message(stream):
    """The next message from a binary stream, or None at its end (a truncated message counts as the end)."""
    head = _read_exactly(stream, 4)
    if head is None:
        return None
    data = _read_exactly(stream, struct.unpack("<I", head)[0])
    return None if data is None else pickle.loads(data)


def _read_exactly(stream, size):
    parts, left = [], size
    while left:
        part = stream.read(left)  # a raw stream may return less than asked
        if not part:
            return None
        parts.append(part)
        left -= len(part)
    return b"".join(parts)


def _watch_for_cancel(stdin, interrupter):
    """Cancel the bake at the first byte on stdin or at its end."""
    try:
        stdin.read(1)
    except (OSError, ValueError):
        pass
    interrupter.cancel()


def _report_percent(out, lock, interrupter, scanning, done):
    while not done.wait(PERCENT_INTERVAL):
        if scanning.is_set():
            with lock:
                write_message(out, ("percent", int(interrupter.percent)))


def _run(job, stdin, out):
    import snowbuild
    from snowbuild import bake as bake_module
    from snowbuild import estimate as estimate_module

    meshes = [snowbuild.Mesh(name, vertices, triangles, quads, sticks)
              for name, vertices, triangles, quads, sticks in job["meshes"]]
    estimate = job.get("estimate")  # None, True (the bake makes one) or a BakeEstimate's fields
    if isinstance(estimate, dict):
        estimate = estimate_module.BakeEstimate(**estimate)
        if job.get("solid_path"):
            try:
                grids, _ = snowbuild.read_vdb(job["solid_path"])
            finally:
                os.unlink(job["solid_path"])
            estimate = dataclasses.replace(estimate, solid=next(iter(grids.values()), None))
    interrupter = snowbuild.Interrupter()
    lock = threading.Lock()
    scanning, done = threading.Event(), threading.Event()

    def progress(p):
        with lock:
            if p.kind == "estimate" and bake.estimate is not None:
                write_message(out, ("estimate", estimate_fields(bake.estimate)))
            write_message(out, ("progress", dataclasses.asdict(p)))
        if p.kind == "scan":
            scanning.set()
        elif p.kind != "estimate":
            scanning.clear()

    bake = bake_module.Bake(meshes, job["settings"], job["directory"], digest=job["digest"], progress=progress,
                            interrupter=interrupter, threads=job.get("threads"),
                            estimate=estimate)
    threading.Thread(target=_watch_for_cancel, args=(stdin, interrupter), daemon=True).start()
    ticker = threading.Thread(target=_report_percent, args=(out, lock, interrupter, scanning, done), daemon=True)
    ticker.start()
    try:
        result = bake.run(1, int(bake.settings["frames"]))
    finally:
        done.set()
        ticker.join()
    with lock:
        write_message(out, ("result", dataclasses.asdict(result)))


def estimate_fields(estimate):
    """A BakeEstimate's fields as plain values, without its level set (which goes as a file)."""
    return {f.name: getattr(estimate, f.name) for f in dataclasses.fields(estimate) if f.name != "solid"}


def _continue_when_orphaned():
    """Ask Linux for SIGCONT when the parent dies: the parent may have paused this process (SIGSTOP) while it
    takes in a frame, and must not leave it stopped for ever by crashing meanwhile. Woken, the process
    finds stdin closed and cancels the bake, keeping its frames."""
    try:
        import ctypes
        import signal

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGCONT), 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: nothing pauses the worker there
        pass


def serve():
    """Run the job read from stdin (see the module's doc); returns the process's exit status."""
    _continue_when_orphaned()
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # print() and the engine's own output go to stderr from here
    try:
        os.nice(NICE)
    except OSError:
        pass
    # What the job needs (numpy unpickles its arrays), imported before it is read: a worker started ahead
    # of its job (the add-on's prestart) does this while the operator estimates.
    import numpy  # noqa: F401
    from snowbuild import bake, estimate  # noqa: F401
    # Unbuffered, so that a cancel byte sent right after the job is left for the watcher to read.
    stdin = io.FileIO(0, "rb", closefd=False)
    job = read_message(stdin)
    if job is None:
        return 2
    write_message(out, ("hello", os.getpid()))
    try:
        _run(job, stdin, out)
    except BaseException as error:  # noqa: BLE001  (the parent needs to know, whatever it was)
        try:
            write_message(out, ("error", type(error).__name__, str(error), traceback.format_exc()))
        except OSError:  # the parent has gone: nobody left to tell
            pass
        return 1
    return 0


def command(package_dir):
    """The interpreter arguments that run serve() with the snowbuild package in ``package_dir``."""
    # os._exit: the thread that waits on stdin for a cancel must not hold up (or abort) the shutdown.
    code = (f"import os, sys; sys.path.insert(0, {package_dir!r}); from snowbuild import worker; "
            f"status = worker.serve(); sys.stderr.flush(); os._exit(status)")
    return ["-I", "-c", code]
