"""One bake, run by snowbuild.bake.Bake, either in a process of its own (start(): the modal operator) or in
the caller's thread (run(): execute(), the command line), with its progress, status line and outcome. No
bpy here.

start() runs the engine in snowbuild.worker at a lower priority (see there why), relayed by a thread of
this process; where no process can be started (no usable interpreter) it bakes in that thread instead and
says so on the console. Neither touches Blender: the progress callback only puts its Progress values into
a thread-safe queue, which the operator's timer drains on the main thread (poll()). cancel() may be called
from any thread; the engine notices within a fraction of a frame and every frame already on disk stays.
"""

import os
import queue
import threading
import time

from . import bake_process, native

# Callables run as observer(job, progress) on the thread running the bake, for every Progress of every job:
# the command line prints through one, tests cancel through one. They must not touch bpy.
observers = []

_current = None

HOLD_LIMIT = 1.0  # s: the longest hold() keeps the engine paused


def current():
    """The bake that is running (there is at most one), or None."""
    return _current if _current is not None and not _current.finished.is_set() else None


def _seconds(seconds):
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


class BakeJob:
    """Bake frames 1..settings['frames'] of ``meshes`` into ``directory``.

    Errors are not raised from run(): they end the job, and outcome() says what happened.
    """

    def __init__(self, meshes, settings, directory, digest, threads=None, estimate=None, sources=None):
        """``sources``: per mesh, the (name, vertices, triangles, quads, sticks) it was made from, for start()
        to hand the bake to a process (None: start() bakes in a thread)."""
        snowbuild = native.load()
        self._sources = sources
        self._estimate_arg = estimate  # as given: a BakeEstimate, True or None (for the worker's job)
        self._process = None  # the WorkerProcess of start(), while it runs
        self.worker_pid = None  # that process's id (None: the bake runs in this process)
        self._held = False  # hold() paused the process
        self._process_percent = None  # its scan conversion's percentage, as last reported
        self.interrupter = snowbuild.Interrupter()
        self.directory = directory
        # estimate: a BakeEstimate made before (the operator's), True to make one first (the command line).
        self._bake = native.submodule("bake").Bake(
            meshes, settings, directory, digest=digest, progress=self._progress,
            interrupter=self.interrupter, threads=threads, estimate=estimate)
        self.total = int(self._bake.settings["frames"])
        self.object_count = len(meshes)
        self.last_done = -1  # the last frame on disk, as far as this job knows
        self.frame_seconds = []  # run time of each frame >= 1 baked by this job
        self.started = self.ended = None
        self.result = self.error = None
        self.cancel_requested = False
        self.cancel_time = None
        self.finished = threading.Event()
        self._events = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._thread = None
        self._began = False  # the driver reported its first step (so an error belongs to a frame)
        self._scan_started = None  # when the scan conversion began (perf_counter), while it runs
        self._on_progress = None

    # ---- running ----------------------------------------------------------------------------------

    def run(self, on_progress=None):
        """Bake in the calling thread until done, canceled or failed; ``on_progress(progress)`` is called
        in this thread for every step (so a caller on Blender's main thread may touch bpy in it)."""
        global _current
        _current = self
        self._on_progress = on_progress
        self.started = time.perf_counter()
        try:
            self.result = self._bake.run(1, self.total)
        except BaseException as error:  # noqa: BLE001  (handed to outcome(); the worker must not die silently)
            self.error = error
        finally:
            self._end()

    def _end(self):
        self.ended = time.perf_counter()
        self.finished.set()
        self._events.put(None)  # wakes a poller; poll() skips it

    def start(self):
        """Bake in a process of its own (or, failing that, in a worker thread); returns at once."""
        global _current
        _current = self
        self.started = time.perf_counter()
        # A daemon, so that quitting Blender mid-frame does not hang on it: the worker process then sees its
        # stdin close and cancels itself, keeping every frame it finished.
        self._thread = threading.Thread(target=self._run_somewhere, name="snow_buildup-bake", daemon=True)
        self._thread.start()

    def _run_somewhere(self):
        if self._sources is None:
            bake_process.discard_prestarted()  # it would have nothing to run
            reason = "the add-on was given no meshes to send it"
        else:
            try:
                if self._run_in_process():
                    return
            except BaseException as error:  # noqa: BLE001  (the job must end, or the UI would wait for ever)
                self.error = error
                self._end()
                return
            reason = "no Python interpreter beside Blender could run the engine"
        print(f"Snow: baking inside Blender instead of in a process of its own: {reason}")
        self.run()

    def _run_in_process(self):
        """Bake in snowbuild.worker; False when no interpreter got as far as taking the job."""
        bake = self._bake
        job = bake_process.job_message(self._sources, bake.settings, bake.directory, bake.digest, bake.threads,
                                       self._estimate_arg)
        try:
            if not any(self._try_interpreter(interpreter, job) for interpreter in bake_process.interpreters()):
                return False
        finally:
            if job["solid_path"] and os.path.exists(job["solid_path"]):
                os.unlink(job["solid_path"])
        self._end()
        return True

    def _try_interpreter(self, interpreter, job):
        try:
            process = bake_process.take_prestarted(interpreter) or bake_process.WorkerProcess(interpreter)
            return self._relay(process, job)
        except bake_process.WorkerUnavailable as error:
            print(f"Snow: {interpreter}: {error}")
            return False

    def _relay(self, process, job):
        """Run the job in ``process``, relaying what it says; False if it ended before it took the job."""
        bake_module = native.submodule("bake")
        process.send(job)
        messages = process.messages()
        first = next(messages, None)
        if first is None or first[0] != "hello":
            process.wait()
            return False
        with self._lock:
            self._process = process
            self.worker_pid = first[1]
        if self.cancel_requested:
            process.cancel()
        for message in messages:
            kind = message[0]
            if kind == "progress":
                self._progress(bake_module.Progress(**message[1]))
            elif kind == "percent":
                self._process_percent = message[1]
            elif kind == "estimate":
                self._bake.estimate = native.submodule("estimate").BakeEstimate(**message[1])
            elif kind == "result":
                self.result = bake_module.BakeResult(**message[1])
            elif kind == "error":
                self.error = _rebuilt_error(message[1], message[2])
                if not isinstance(self.error, (ValueError, OSError)):  # not the user's to fix: how it came
                    print(message[3], end="")
        process.wait()
        with self._lock:
            self._process = None
        if self.result is None and self.error is None:
            self.error = RuntimeError(f"the bake process ended without finishing ({process.exit_text()}); the "
                                      "frames already on disk are kept, and Resume continues from them")
        return True

    def cancel(self):
        if not self.cancel_requested:
            self.cancel_time = time.perf_counter()
        self.cancel_requested = True
        self.interrupter.cancel()
        with self._lock:
            process = self._process
        if process is not None:
            process.resume()
            process.cancel()

    def hold(self):
        """Pause the engine while Blender takes in a frame that landed (main thread; resume with release()).

        Even at a lower priority the engine slows Blender's evaluation and redraw of a new frame (they share
        the CPU's caches and, with a software renderer, its cores): measured on the demo scene in Xvfb, the
        main loop's pass that shows a frame took 0.24-0.31 s with the bake running, 0.19-0.21 s without.
        Does nothing for a bake in a thread, or once canceled."""
        with self._lock:
            process = self._process if not self.cancel_requested else None
            self._held = process is not None
        if process is not None:
            process.pause()
            # Should the ticks that release it stop coming (the operator ended some other way), the engine
            # goes on by itself.
            timer = threading.Timer(HOLD_LIMIT, self.release)
            timer.daemon = True
            timer.start()

    def release(self):
        """Let a held engine go on (any thread; nothing happens unless it is held)."""
        with self._lock:
            process, self._held = (self._process if self._held else None), False
        if process is not None:
            process.resume()

    def engine_percent(self):
        """The engine's scan-conversion percentage, wherever the engine runs."""
        if self._process_percent is not None:
            return self._process_percent
        return self.interrupter.percent

    def stop_latency(self):
        """Seconds from cancel() to the end of the bake (None unless canceled and ended)."""
        if self.cancel_time is None or self.ended is None:
            return None
        return self.ended - self.cancel_time

    def wait(self, timeout=None):
        return self.finished.wait(timeout)

    def _progress(self, progress):
        with self._lock:
            self._began = True
            if progress.kind == "scan":
                self._scan_started = time.perf_counter()
            if progress.kind in ("frame", "resume", "up_to_date"):
                self.last_done = max(self.last_done, progress.frame)
            if progress.kind == "frame" and progress.frame >= 1:
                self.frame_seconds.append(progress.seconds)
        self._events.put(progress)
        for observer in list(observers):
            observer(self, progress)
        if self._on_progress is not None:
            self._on_progress(progress)

    def poll(self):
        """The Progress values reported since the last poll, oldest first (main thread)."""
        events = []
        while True:
            try:
                event = self._events.get_nowait()
            except queue.Empty:
                return events
            if event is not None:
                events.append(event)

    # ---- telling the user -------------------------------------------------------------------------

    def seconds_per_frame(self):
        with self._lock:
            return sum(self.frame_seconds) / len(self.frame_seconds) if self.frame_seconds else None

    def elapsed(self):
        end = self.ended if self.ended is not None else time.perf_counter()
        return end - self.started if self.started is not None else 0.0

    @property
    def estimate(self):
        """The bake's snowbuild.estimate.BakeEstimate, once it has one (None for a Resume)."""
        return self._bake.estimate

    def scan_percent(self):
        """How far the scan conversion is, 0..100 (None when it is not running): the engine's percentage, or
        where that stands still, the estimate's clock (elapsed / estimated time), up to 90%. OpenVDB reports
        nothing while it voxelizes the triangles, which is a third of the time of a large plane's scan: the
        bar would stand still for many seconds, then jump."""
        with self._lock:
            started = self._scan_started if self.last_done < 0 else None
        if started is None:
            return None
        engine = self.engine_percent()
        estimate = self.estimate
        if estimate is None or not estimate.scan_seconds:
            return engine
        clock = min(90.0, 100.0 * (time.perf_counter() - started) / estimate.scan_seconds)
        return max(engine, int(clock))

    def status(self, hint="Esc to cancel"):
        """'frame 12/48 · 3.1 s/frame · Esc to cancel' for the frame being baked now; during the scan
        conversion 'scan-converting 2 objects · 37% · 12 s of about 40 s · Esc to cancel'."""
        with self._lock:
            running = self.last_done + 1
            scan_started = self._scan_started
        if self.cancel_requested and not self.finished.is_set():
            parts = [f"canceling frame {running}/{self.total}"]
        elif running == 0:
            parts = [f"scan-converting {self.object_count} object{'s' if self.object_count != 1 else ''}"]
            if scan_started is not None:
                parts.append(f"{self.scan_percent() or 0}%")
                seconds = time.perf_counter() - scan_started
                scan_estimate = self.estimate.scan_seconds if self.estimate is not None else None
                parts.append(f"{seconds:.0f} s" + (f" of about {_seconds(scan_estimate)}"
                                                   if scan_estimate is not None else ""))
        else:
            parts = [f"frame {min(running, self.total)}/{self.total}"]
        per_frame = self.seconds_per_frame()
        if per_frame is not None:
            parts.append(f"{per_frame:.1f} s/frame")
        if hint and not self.cancel_requested:
            parts.append(hint)
        return " · ".join(parts)

    def fraction(self):
        """How far the bake is, 0..1: the scan conversion (by scan_percent()) takes its share of the estimated
        time (one frame's share without an estimate), the frames the rest."""
        estimate = self.estimate
        share = 1.0 / (self.total + 1)
        if estimate is not None and estimate.total_seconds:
            share = estimate.scan_seconds / estimate.total_seconds
        if self.last_done < 0:
            percent = self.scan_percent()
            return share * (percent or 0) / 100.0
        return min(1.0, share + (1.0 - share) * self.last_done / max(self.total, 1))

    def outcome(self):
        """(level, text) once finished: level is 'INFO', 'WARNING' (canceled) or 'ERROR'."""
        if self.error is not None:
            reason = " ".join(str(self.error).split()) or type(self.error).__name__
            if self._began:
                return "ERROR", f"Snow: failed at frame {self.last_done + 1}: {reason}"
            return "ERROR", f"Snow: {reason}"
        result = self.result
        if result is None:
            return "ERROR", "Snow: the bake did not finish"
        if result.canceled:
            kept = f"frames 0-{self.last_done} kept" if self.last_done >= 0 else "no frame was finished"
            return "WARNING", f"Snow: {result.message} ({kept})"
        if not result.written:
            return "INFO", f"Snow: frames 1-{self.total} were already baked"
        return "INFO", f"Snow: complete ({self.elapsed():.1f} s)"

    @property
    def succeeded(self):
        return self.error is None and self.result is not None and not self.result.canceled


def _rebuilt_error(name, message):
    """The worker's exception as one of the same class here, where this side has it (the engine's and the
    bake's own, or a builtin), else a RuntimeError with its text."""
    import builtins

    for module in (native.load(), native.submodule("bake"), native.submodule("cache_files"), builtins):
        cls = getattr(module, name, None)
        if isinstance(cls, type) and issubclass(cls, BaseException):
            try:
                return cls(message)
            except Exception:  # noqa: BLE001  (a constructor that wants other arguments)
                break
    return RuntimeError(f"{name}: {message}")
