"""Shared set-up of the Blender tests: import paths, a small check runner and scene helpers.

Each test_*.py runs in its own ``blender --background --factory-startup --python FILE`` and ends with
sys.exit, because Blender itself exits 0 after a script raises.
"""

import os
import sys
import time
import traceback

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
ADDON_DIR = os.path.join(REPO, "addon")


def build_python_dir():
    return os.environ.get("SNOWBUILD_PYTHONPATH") or os.path.join(REPO, "build", "python")


def setup_paths(engine=True):
    """Make ``import snow_buildup`` work, and ``import snowbuild`` too unless ``engine`` is False."""
    paths = [build_python_dir(), ADDON_DIR] if engine else [ADDON_DIR]
    for path in paths:
        if path not in sys.path:
            sys.path.insert(0, path)


def hide_engine():
    """Take every directory holding a snowbuild package (build dir, PYTHONPATH entries) off sys.path."""
    sys.path[:] = [p for p in sys.path if not os.path.isdir(os.path.join(p or ".", "snowbuild"))]
    check("snowbuild" not in sys.modules, "snowbuild was imported before hide_engine()")


def run(*tests):
    """Run each test function, print one line per test and exit 1 if any failed."""
    failed = 0
    for test in tests:
        start = time.perf_counter()
        try:
            test()
        except Exception:  # noqa: BLE001  (a test failure of any kind)
            failed += 1
            traceback.print_exc()
            print(f"FAIL {test.__name__}", flush=True)
        else:
            print(f"ok   {test.__name__} ({time.perf_counter() - start:.2f} s)", flush=True)
    sys.stdout.flush()
    sys.exit(1 if failed else 0)


def check(condition, message):
    if not condition:
        raise AssertionError(message)


def run_driver_in_window(driver, args, blend=None, env=None):
    """Run an interactive driver (see _driver.py) in a real Blender window under xvfb-run, print its
    RESULT and CHECK lines and check that it passed; False (skipped, said why) without xvfb-run."""
    import bpy
    import shutil
    import subprocess

    xvfb = shutil.which("xvfb-run")
    if xvfb is None:
        print("     skipped: no xvfb-run (Debian package xvfb)")
        return False
    # A small window: Xvfb draws in software, and a large one makes every redraw slow.
    command = [xvfb, "-a", bpy.app.binary_path, "--factory-startup", "--enable-event-simulate",
               "--window-geometry", "0", "0", "800", "600"] + ([blend] if blend else []) + \
              ["--python", driver, "--"] + list(args)
    env = env or dict(os.environ, SNOWBUILD_PYTHONPATH=build_python_dir())
    run = subprocess.run(command, capture_output=True, text=True, timeout=85, env=env)
    output = run.stdout + run.stderr
    for line in run.stdout.splitlines():
        if line.startswith(("RESULT", "CHECK", "DRIVER")):
            print(f"     {line}")
    check("Traceback" not in output, f"the driver raised:\n{output[-3000:]}")
    check(run.returncode == 0 and "DRIVER OK" in run.stdout, f"exit {run.returncode}:\n{output[-3000:]}")
    return True


def clear_scene():
    import bpy

    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    for datablocks in (bpy.data.meshes, bpy.data.volumes, bpy.data.cameras, bpy.data.lights):
        for block in list(datablocks):
            datablocks.remove(block)


def link(ob):
    import bpy

    bpy.context.scene.collection.objects.link(ob)
    return ob


def cube_object(name, size=2.0):
    import bmesh
    import bpy

    mesh = bpy.data.meshes.new(name)
    bm = bmesh.new()
    bmesh.ops.create_cube(bm, size=size)
    bm.to_mesh(mesh)
    bm.free()
    return link(bpy.data.objects.new(name, mesh))


def select_only(objects):
    import bpy

    for ob in bpy.context.view_layer.objects:
        ob.select_set(False)
    for ob in objects:
        ob.select_set(True)


def world_vertices(ob):
    """Evaluated vertices of ``ob`` in world space, through mathutils (independent of mesh_export)."""
    import bpy
    import numpy as np

    ob_eval = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ob_eval.to_mesh()
    try:
        matrix = ob_eval.matrix_world.copy()
        points = np.array([tuple(matrix @ v.co) for v in mesh.vertices], dtype=np.float64).reshape(-1, 3)
    finally:
        ob_eval.to_mesh_clear()
    return points


def world_bbox(ob):
    points = world_vertices(ob)
    check(len(points) > 0, f"'{ob.name}' evaluates to no vertices")
    return points.min(axis=0), points.max(axis=0)


def box_mesh(snowbuild, name, lo, hi):
    """An axis-aligned box as a snowbuild.Mesh (outward quads)."""
    import numpy as np

    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=np.float64)
    vertices = np.asarray(lo) + corners * (np.asarray(hi) - np.asarray(lo))
    quads = np.array([[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]])
    return snowbuild.Mesh(name, vertices, None, quads)


def snow_scene(sphere_segments=24):
    """A 1.5 m ground plane, a sphere resting above it and a box: the tiny scene the bake tests snow on.

    Returns (ground, sphere, box), all selected and nothing else.
    """
    import bmesh
    import bpy
    from mathutils import Matrix

    clear_scene()

    def made(name, build, location):
        mesh = bpy.data.meshes.new(name)
        bm = bmesh.new()
        build(bm)
        bm.to_mesh(mesh)
        bm.free()
        ob = link(bpy.data.objects.new(name, mesh))
        ob.location = location
        return ob

    ground = made("Ground", lambda bm: bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=0.75),
                  (0.0, 0.0, 0.0))
    sphere = made("Sphere", lambda bm: bmesh.ops.create_uvsphere(
        bm, u_segments=sphere_segments, v_segments=sphere_segments // 2, radius=0.3), (-0.15, 0.0, 0.45))
    box = made("Box", lambda bm: bmesh.ops.create_cube(bm, size=0.3, matrix=Matrix.Identity(4)),
               (0.45, 0.35, 0.15))
    select_only([ground, sphere, box])
    bpy.context.view_layer.objects.active = sphere
    return ground, sphere, box


def configure(cache_directory, voxel_size=0.06, radius=0.08, snowfall=0.03, frame_start=1, frame_end=4, **more):
    """Set the scene's Snow settings for a quick bake; returns the property group."""
    import bpy

    p = bpy.context.scene.snow_buildup
    p.cache_directory = cache_directory
    p.voxel_size, p.radius, p.snowfall = voxel_size, radius, snowfall
    p.frame_start, p.frame_end = frame_start, frame_end
    for name, value in more.items():
        setattr(p, name, value)
    return p


def evaluated_points(ob, frame=None):
    """World-space vertices of ``ob`` as evaluated at scene ``frame`` (default: the current one)."""
    import bpy

    if frame is not None:
        bpy.context.scene.frame_set(frame)
    return world_vertices(ob)


def expect_operator_error(call, *fragments):
    """Run ``call`` (a bpy.ops call); it must fail with a report containing every fragment."""
    try:
        result = call()
    except RuntimeError as error:
        message = str(error)
    else:
        raise AssertionError(f"the operator returned {result} instead of reporting an error")
    print(f"     reported: {message.strip()}")
    for fragment in fragments:
        check(fragment in message, f"{fragment!r} not in {message!r}")
    return message
