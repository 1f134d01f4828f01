"""The command line: ``python3 -m snowbuild run SCENE --out DIR`` bakes a scene file without Blender.

Commands:

* ``run SCENE --out DIR [--frames 1-24 | --frames 24] [--threads N] [--SETTING VALUE ...]`` bakes frames
  into DIR (snow_NNNN.vdb and .json, see snowbuild.bake), continuing a bake of the same scene and settings
  that DIR already holds. ``--voxel-size``, ``--temperature``, ``--radius``, ``--snowfall``, ``--seed``
  and every other setting of the scene format override the scene file's. One line per frame on stdout.
* ``check SCENE``: validate a scene file and print what it holds.
* ``free DIR``: delete the files a bake wrote in DIR, and nothing else.

Exit status: 0 on success, 2 on bad input (one line ``snowbuild: error: ...`` on stderr, no traceback),
130 when interrupted with Ctrl-C (after the frame being run is dropped; finished frames stay in DIR).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from typing import Any, Optional, Sequence

from . import _core
from . import bake as _bake
from . import scene as _scene

PROG = "snowbuild"
MAX_MESSAGE = 500  # characters of an error message


class UserError(Exception):
    """Bad input found by the command line itself."""


def _setting_options() -> list[tuple[str, str, type]]:
    """(option, setting, type) for every setting but 'frames'."""
    types = {"choice": str, "int": int, "float": float}
    return [("--" + row["name"].replace("_", "-"), row["name"], types[row["kind"]])
            for row in _scene.settings_schema() if row["name"] != "frames"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Snow Buildup without Blender: bake a scene file's "
                                "snow into OpenVDB files, frame by frame.")
    p.add_argument("--version", action="version", version=f"{PROG} {_core.__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="bake a scene into a directory of frames",
                         description="Bake SCENE into DIR: snow_0000.vdb (before any snow) and snow_NNNN.vdb/.json "
                                     "for frames up to the last; continues a matching bake already in DIR.")
    run.add_argument("scene", metavar="SCENE", help="scene file (JSON; see SCENE_FORMAT.md)")
    run.add_argument("--out", "-o", required=True, metavar="DIR", help="directory for the frames")
    run.add_argument("--frames", metavar="RANGE",
                     help="N (frames 1..N) or FIRST-LAST; default: the scene's 'frames' setting")
    run.add_argument("--threads", type=int, metavar="N", help="engine threads (0 = all cores)")
    group = run.add_argument_group("settings", "override the scene file's settings")
    for opt, name, typ in _setting_options():
        group.add_argument(opt, dest=f"set_{name}", type=typ, metavar="X", help=f"setting '{name}'")

    chk = sub.add_parser("check", help="validate a scene file and print what it holds")
    chk.add_argument("scene", metavar="SCENE")

    fr = sub.add_parser("free", help="delete the frames a bake wrote in a directory (nothing else)")
    fr.add_argument("directory", metavar="DIR")
    return p


def _say(line: str) -> None:
    print(line, flush=True)


def _run(args: argparse.Namespace) -> int:
    sc = _scene.load_scene(args.scene)
    overrides = {k[4:]: v for k, v in vars(args).items() if k.startswith("set_") and v is not None}
    if overrides:
        sc = sc.with_settings(overrides)
    if args.frames is not None:
        try:
            first, last = _bake.parse_frames(args.frames)
        except ValueError as error:
            raise UserError(str(error)) from None
    else:
        first, last = 1, int(sc.settings["frames"])
        if last < 1:
            first = 0
    if args.threads is not None and args.threads < 0:
        raise UserError(f"--threads must be >= 0 (0 = all cores), got {args.threads}")
    interrupter = _core.Interrupter()
    # Python turns SIGINT into KeyboardInterrupt only if it was not ignored when the process started, and
    # a command started in the background by a non-interactive shell (`snowbuild run ... &`, a CI job)
    # inherits it ignored: `kill -INT` then did nothing and the bake ran to the end.
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)
    # estimate=True: what the bake will cost (a quick probe) is printed before the scan conversion.
    job = _bake.Bake.from_scene(sc, args.out, interrupter=interrupter, threads=args.threads,
                                progress=lambda p: _print_progress(p), estimate=True)
    outcome: dict[str, Any] = {}
    finished = threading.Event()

    def work() -> None:
        try:
            outcome["result"] = job.run(first, last)
        except BaseException as e:  # handed to the main thread
            outcome["error"] = e
        finally:
            finished.set()

    # The bake runs in a worker so that Ctrl-C reaches the main thread while a frame runs in native code.
    # Wait on an Event, not Thread.join(): a join interrupted by KeyboardInterrupt may return early.
    worker = threading.Thread(target=work, name="snowbuild-bake", daemon=True)
    worker.start()
    try:
        while not finished.wait(0.1):
            pass
    except KeyboardInterrupt:
        interrupter.cancel()
        print(f"{PROG}: interrupted; stopping after cleaning up (Ctrl-C again to quit at once)",
              file=sys.stderr, flush=True)
        try:
            while not finished.wait(0.1):
                pass
        except KeyboardInterrupt:
            sys.stderr.flush()
            os._exit(130)  # the engine is still running in the worker: no interpreter shutdown under it
        worker.join()
        res = outcome.get("result")
        what = res.message if res is not None and res.message else "interrupted"
        k = _bake.cached_frames(args.out)
        kept = f"frames 0-{k} are in {args.out}" if k >= 0 else "no frame was finished"
        print(f"{PROG}: {what}; {kept}", file=sys.stderr, flush=True)
        return 130
    worker.join()
    if "error" in outcome:
        raise outcome["error"]
    res = outcome["result"]
    if res.canceled:  # not by Ctrl-C here (the CLI cancels only then), but report it the same way
        print(f"{PROG}: {res.message}", file=sys.stderr, flush=True)
        return 130
    return 0


def _print_progress(p: _bake.Progress) -> None:
    line = p.line()
    if line:
        _say(line)


def _check(args: argparse.Namespace) -> int:
    sc = _scene.load_scene(args.scene)
    meshes = sc.meshes()
    for obj, m in zip(sc.baked_objects(), meshes):
        role = f", role {obj.role}" if obj.role != "receive" else ""
        held = f", snow sticks on {m.triangle_count + m.quad_count - m.non_sticking_faces} faces" \
            if obj.role == "receive" and m.non_sticking_faces else ""
        _say(f"object {m.name!r}: {obj.source}, {m.vertex_count} vertices, {m.triangle_count} triangles, "
             f"{m.quad_count} quads, area {m.area:.4g} m2{role}{held}")
    for obj in sc.objects:
        if obj.role == "ignore":
            _say(f"object {obj.name!r}: {obj.source}, role ignore (left out of the bake)")
    s = sc.settings
    hw = _bake.band_half_width(s["radius"], s["voxel_size"]) if "radius" in s else 3.0
    est = _core.estimate_scan_bytes(meshes, s["voxel_size"], hw)
    _say("settings: " + ", ".join(f"{k}={v}" for k, v in s.items()))
    _say(f"scan conversion: band half width {hw:g} voxels, about {est / 2**20:.1f} MiB")
    return 0


def _free(args: argparse.Namespace) -> int:
    removed = _bake.free(args.directory)
    _say(f"removed {len(removed)} files from {args.directory}")
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "run":
            return _run(args)
        if args.command == "check":
            return _check(args)
        return _free(args)
    except KeyboardInterrupt:
        return 130
    except _core.Cancelled as e:  # a RuntimeError: keep it apart from the errors below
        print(f"{PROG}: {e}", file=sys.stderr)
        return 130
    except (UserError, ValueError, OSError, RuntimeError) as e:
        msg = " ".join(str(e).split()) or type(e).__name__
        if len(msg) > MAX_MESSAGE:  # never pages of a file or a number: the start says what is wrong
            msg = msg[:MAX_MESSAGE - 20] + " ... (message cut)"
        print(f"{PROG}: error: {msg}", file=sys.stderr)
        return 2
