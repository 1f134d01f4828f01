"""Without a loadable engine the add-on still enables, and every path says what is wrong and what to do."""

import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402
from _support import check  # noqa: E402

# The engine stays off sys.path; the add-on is staged in a temporary folder with a broken bundled copy.
STAGE = tempfile.mkdtemp(prefix="snow_missing_")
shutil.copytree(os.path.join(_support.ADDON_DIR, "snow_buildup"), os.path.join(STAGE, "snow_buildup"),
                ignore=shutil.ignore_patterns("__pycache__", "snowbuild"))
sys.path.insert(0, STAGE)
_support.hide_engine()

import addon_utils  # noqa: E402
import bpy  # noqa: E402


def _load_error():
    from snow_buildup import native

    native._module = None
    try:
        native.load()
    except native.NativeModuleError as error:
        return str(error)
    raise AssertionError("native.load() succeeded without an engine")


def test_enable_without_engine():
    module = addon_utils.enable("snow_buildup", default_set=False, handle_error=None)
    check(module is not None, "addon_utils.enable returned None")
    check(hasattr(bpy.types, "SNOW_BUILDUP_OT_convert_selected"), "operator not registered")


def test_missing_engine_message():
    message = _load_error()
    print(f"     {message}")
    check("no bundled engine" in message and "no snowbuild package on sys.path" in message, message)
    check("PYTHONPATH" in message and ".zip" in message, f"message does not say what to do: {message}")


def test_operator_reports_missing_engine():
    _support.select_only([_support.cube_object("Box")])
    try:
        bpy.ops.snow_buildup.convert_selected(filepath=os.path.join(STAGE, "out.vdb"))
    except RuntimeError as error:
        check("cannot load its engine" in str(error), f"operator error: {error}")
    else:
        raise AssertionError("the operator ran without an engine")


def test_broken_bundled_engine_message():
    bundled = os.path.join(STAGE, "snow_buildup", "snowbuild")
    os.makedirs(bundled)
    with open(os.path.join(bundled, "__init__.py"), "w") as f:
        f.write('raise ImportError("libopenvdb.so.10.0: cannot open shared object file")\n')
    message = _load_error()
    print(f"     {message}")
    check("bundled in the add-on does not load" in message and "libopenvdb.so.10.0" in message, message)


def test_disable():
    addon_utils.disable("snow_buildup", default_set=False, handle_error=None)
    check(not hasattr(bpy.types, "SNOW_BUILDUP_OT_convert_selected"), "operator still registered")


try:
    _support.run(
        test_enable_without_engine,
        test_missing_engine_message,
        test_operator_reports_missing_engine,
        test_broken_bundled_engine_message,
        test_disable,
    )
finally:
    shutil.rmtree(STAGE, ignore_errors=True)
