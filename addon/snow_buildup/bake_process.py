"""The modal bake's engine process: snowbuild.worker started with the interpreter Blender runs, fed the job,
and its messages read back. No bpy here (see snowbuild.worker for why a process and its protocol).
"""

import dataclasses
import os
import signal
import subprocess
import sys
import tempfile
import threading

from . import native

_spare_lock = threading.Lock()
_spare = None  # (interpreter, WorkerProcess) started by prestart() and not yet given a job


class WorkerUnavailable(RuntimeError):
    """No process could be started for the bake (the caller bakes in a thread instead)."""


def interpreters():
    """Python executables that can run the engine, best first: the one Blender was built with (its own
    bundled one in an official build; /usr/bin/python3.11 for Debian's), then sys.executable (which may be
    a wrapper such as a pyenv shim, hence not first)."""
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    candidates = [os.path.join(sys.base_prefix, "bin", f"python{version}"),
                  os.path.join(sys.base_prefix, "bin", "python3"), sys.executable]
    seen = []
    for path in candidates:
        if path and path not in seen and os.path.isfile(path) and os.access(path, os.X_OK):
            seen.append(path)
    return seen


def job_message(meshes, settings, directory, digest, threads, estimate):
    """The job for snowbuild.worker: ``meshes`` as (name, vertices, triangles, quads, sticks) arrays;
    ``estimate`` a BakeEstimate, True or None. An estimate's level set goes through a private temporary
    VDB file (the worker deletes it once read)."""
    fields, solid_path = estimate, None
    if dataclasses.is_dataclass(estimate):
        fields = native.submodule("worker").estimate_fields(estimate)
        if estimate.solid is not None:
            handle, solid_path = tempfile.mkstemp(prefix="snow_buildup_solid_", suffix=".vdb")
            os.close(handle)
            native.load().write_vdb(solid_path, [estimate.solid])
    return {"meshes": list(meshes), "settings": dict(settings), "directory": os.fspath(directory),
            "digest": digest, "threads": threads, "estimate": fields, "solid_path": solid_path}


def prestart():
    """Start a worker before its job exists, so that its interpreter's start and imports (0.3-0.4 s of the
    demo scene's first frame in Xvfb) overlap the operator's estimate; the next take_prestarted() gets it.
    Called on Blender's main thread, which outlives any worker (see WorkerProcess). Where no interpreter
    starts, nothing: the bake then finds that out as it would have."""
    global _spare
    discard_prestarted()
    for interpreter in interpreters():
        try:
            process = WorkerProcess(interpreter)
        except WorkerUnavailable:
            continue
        with _spare_lock:
            _spare = (interpreter, process)
        return


def take_prestarted(interpreter):
    """The worker prestart() started with ``interpreter``, or None; the caller owns it from here."""
    global _spare
    with _spare_lock:
        spare, _spare = _spare, None
    if spare is None:
        return None
    if spare[0] == interpreter:
        return spare[1]
    spare[1].discard()
    return None


def discard_prestarted():
    """End the worker prestart() left waiting (the bake was not confirmed, or could not start)."""
    global _spare
    with _spare_lock:
        spare, _spare = _spare, None
    if spare is not None:
        spare[1].discard()


class WorkerProcess:
    """One running snowbuild.worker: send() the job, then messages() until it ends; cancel() from any thread.

    The thread that starts it must outlive it: Linux sends the worker its parent-death signal (SIGCONT, see
    pause()) when that thread ends. BakeJob starts it in the thread that relays its messages and waits, or
    prestart() on Blender's main thread."""

    def __init__(self, interpreter):
        package_dir = os.path.dirname(os.path.dirname(os.path.abspath(native.load().__file__)))
        worker = native.submodule("worker")
        self._worker = worker
        try:
            self._process = subprocess.Popen([interpreter] + worker.command(package_dir), stdin=subprocess.PIPE,
                                             stdout=subprocess.PIPE, close_fds=True)
        except OSError as error:
            raise WorkerUnavailable(f"{interpreter} does not start ({error})") from error

    def send(self, job):
        try:
            self._worker.write_message(self._process.stdin, job)
        except (OSError, ValueError) as error:  # the process died at once (a broken interpreter)
            raise WorkerUnavailable(f"the bake process ended before it took the job ({self.exit_text()})") from error

    def messages(self):
        """The worker's messages, oldest first, until it closes its end."""
        while True:
            message = self._worker.read_message(self._process.stdout)
            if message is None:
                return
            yield message

    def cancel(self):
        try:
            self._process.stdin.write(b"c")
            self._process.stdin.flush()
        except (OSError, ValueError):  # already gone: nothing left to cancel
            pass

    def pause(self):
        """Stop the process where it is (SIGSTOP), until resume(); it cannot be left stopped by a Blender that
        dies meanwhile (snowbuild.worker asks for SIGCONT at its parent's death)."""
        self._signal(signal.SIGSTOP)

    def resume(self):
        self._signal(signal.SIGCONT)

    def _signal(self, number):
        # Popen.send_signal does nothing once the process has been waited for, so its pid, free for reuse
        # by then, is never signalled.
        try:
            self._process.send_signal(number)
        except OSError:  # exited in between
            pass

    def wait(self):
        try:
            self._process.stdin.close()
        except (OSError, ValueError):
            pass
        return self._process.wait()

    def discard(self):
        """End a worker that was never sent a job: it sees its stdin close and exits; reaped by a thread."""
        threading.Thread(target=self.wait, name="snow_buildup-reap", daemon=True).start()

    def exit_text(self):
        code = self._process.poll()
        if code is None:
            return "still running"
        return f"killed by signal {-code}" if code < 0 else f"exit status {code}"
