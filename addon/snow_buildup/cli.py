"""Accumulate Snow headless, on a .blend, with the same settings, cache and objects as the panel:

    blender -b scene.blend --python-expr "import snow_buildup.cli as c; c.main()" -- [options]

Options (all optional):

* ``--frames 1-24`` (scene frames Start-End; ``24`` means 1-24), ``--cache DIR`` (default: the scene's
  Cache setting, ``//snow_cache/<scene>/``), ``--objects A,B`` (default: the objects of the cached bake when it can
  be resumed, else the selected objects), ``--output snow|surface``, ``--free`` (free the cache first),
  ``--save [PATH]`` (save the .blend with the snow objects; PATH saves a copy elsewhere), and every
  setting of the panel as ``--voxel-size 0.05``, ``--temperature -8`` ... (units as in ``--help``).

One progress line per frame on stdout. Exit status: 0 when every frame is baked (and saved, with
``--save``), 1 when the bake or the save failed, 2 for bad options, 130 when interrupted (the frames
finished so far stay in the cache). The add-on is registered if it is not enabled.
"""

import argparse
import math
import sys

import bpy

from . import baking, cache, native, settings_table

PROG = "snow_buildup.cli"


class UsageError(Exception):
    pass


def main(argv=None):
    """Run and exit Blender with the status (Blender would exit 0 after a script raises)."""
    sys.stdout.flush()
    sys.exit(run(argv))


def run(argv=None):
    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    try:
        _ensure_registered()
        args = build_parser().parse_args(argv)
        return _bake(args)
    except SystemExit as exit_:  # argparse: --help (0) or a bad option (2)
        return exit_.code if isinstance(exit_.code, int) else 2
    except UsageError as error:
        _error(str(error))
        return 2
    except (ValueError, RuntimeError, OSError) as error:
        _error(str(error))
        return 1


def _error(text):
    print(f"{PROG}: error: {' '.join(text.split())}", file=sys.stderr, flush=True)


def _say(text):
    print(text, flush=True)


def _ensure_registered():
    if not hasattr(bpy.types.Scene, "snow_buildup"):
        sys.modules[__package__].register()


def _setting_rows():
    try:
        return baking.visible_settings()
    except native.NativeModuleError:
        return list(settings_table.SETTINGS)  # --help still works; the bake reports the engine error


def build_parser():
    parser = argparse.ArgumentParser(prog=PROG, description="Accumulate Snow on a .blend without the UI.")
    parser.add_argument("--frames", metavar="RANGE", help="scene frames START-END, or END for 1-END")
    parser.add_argument("--cache", metavar="DIR", help="cache directory ('//' is the .blend's folder)")
    parser.add_argument("--objects", metavar="NAMES", help="comma-separated mesh objects to bake")
    parser.add_argument("--output", choices=("snow", "surface"), help="mesh the snow layer or snow + objects")
    parser.add_argument("--free", action="store_true", help="free the cache before baking")
    parser.add_argument("--save", nargs="?", const="", metavar="PATH",
                        help="save the .blend with the snow objects (to PATH if given)")
    group = parser.add_argument_group("settings", "override the scene's Snow settings")
    for s in _setting_rows():
        option = "--" + s.name.replace("_", "-")
        if s.kind == "enum":
            group.add_argument(option, dest=s.name, choices=[i[0] for i in s.items], help=s.label)
        else:
            unit = f" ({s.cli_help})" if s.cli_help else ""
            group.add_argument(option, dest=s.name, type=int if s.kind == "int" else float, metavar="X",
                               help=f"{s.label}{unit}")
    return parser


def _apply_options(scene, args):
    p = baking.props(scene)
    if args.frames:
        try:
            p.frame_start, p.frame_end = native.submodule("bake").parse_frames(args.frames)
        except ValueError as error:
            raise UsageError(str(error)) from None
    if args.cache is not None:
        if not args.cache.strip():
            raise UsageError("--cache: give a directory, e.g. //snow_cache/ (next to the .blend)")
        p.cache_directory = args.cache
    if args.output:
        p.output = args.output.upper()
    for s in _setting_rows():
        value = getattr(args, s.name, None)
        if value is None:
            continue
        option = f"--{s.name.replace('_', '-')}"
        if isinstance(value, float) and not math.isfinite(value):
            raise UsageError(f"{option} must be a finite number, got {value}")
        wanted = settings_table.property_value(s, value)
        try:
            setattr(p, s.name, wanted)
        except (TypeError, ValueError, OverflowError):  # an int past what Blender's property holds
            raise UsageError(f"{option} {value} is out of range for {s.label}") from None
        # Blender clamps a property to its range without a word; say so instead of baking something else.
        if s.kind != "enum" and abs(getattr(p, s.name) - wanted) > 1e-6 * (1 + abs(wanted)):
            raise UsageError(f"{option} {value:g} is out of range for {s.label}")


def _select(context, names):
    objects = []
    for name in (n.strip() for n in names.split(",") if n.strip()):
        ob = bpy.data.objects.get(name)
        if ob is None or ob.name not in context.view_layer.objects:
            raise UsageError(f"--objects: there is no object {name!r} in the scene")
        objects.append(ob)
    for ob in context.view_layer.objects:
        ob.select_set(ob in objects)


def _bake(args):
    context = bpy.context
    scene = context.scene
    _apply_options(scene, args)
    if args.free:
        _say(f"Snow: freed {len(baking.free(scene))} files in {baking.cache_directory(scene)}")
    if args.objects:
        _select(context, args.objects)
    info = baking.cache_info(scene)
    resume = not args.objects and bool(baking.props(scene).objects) and not info.empty
    _say(f"Snow: {'resuming' if resume else 'baking'} scene frames {baking.props(scene).frame_start}-"
         f"{baking.props(scene).frame_end} into {baking.cache_directory(scene)} ({cache.frame_range_text(info)})")
    try:
        # The estimate (a quick probe) is printed before the scan conversion; the command line never asks.
        job, warnings = baking.prepare(context, resume, estimated=True)
    except (ValueError, RuntimeError, OSError) as error:
        _error(f"Snow: {error}")
        return 1
    for warning in warnings:  # before the bake, which may take long: a skipped object is news now
        _say(f"Snow: warning: {warning}")
    job.run(_print_progress)
    baking.finish(scene, job)
    level, text = job.outcome()
    _say(text)
    if isinstance(job.error, KeyboardInterrupt):
        return 130
    if not job.succeeded:
        return 1
    p = baking.props(scene)
    if p.mesh_object is not None:
        _say(f"Snow: objects '{p.volume_object.name}' (volume) and '{p.mesh_object.name}' (mesh, grid "
             f"'{settings_table.GRID_OF_OUTPUT[p.output]}')")
    if args.save is not None:
        return _save(args.save)
    return 0


def _print_progress(progress):
    line = progress.line()
    if line:
        _say(f"Snow: {line}")


def _save(path):
    try:
        if path:
            bpy.ops.wm.save_as_mainfile(filepath=bpy.path.abspath(path))
        elif bpy.data.filepath:
            bpy.ops.wm.save_mainfile()
        else:
            _error("--save: the .blend has never been saved; give a path, --save PATH")
            return 1
    except RuntimeError as error:
        _error(f"saving failed: {error}")
        return 1
    _say(f"Snow: saved {bpy.data.filepath}")
    return 0
