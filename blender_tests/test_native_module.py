"""The engine loads inside Blender, matches the add-on's version, and the add-on registers."""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

_support.setup_paths()

import bpy  # noqa: E402

import snow_buildup  # noqa: E402
from snow_buildup import native  # noqa: E402
from _support import check  # noqa: E402


def test_version_matches_bl_info():
    snowbuild = native.load()
    expected = ".".join(map(str, snow_buildup.bl_info["version"]))
    check(snowbuild.__version__ == expected, f"snowbuild {snowbuild.__version__} != bl_info {expected}")
    check(snow_buildup.bl_info["blender"] == (3, 4, 0), f"bl_info blender {snow_buildup.bl_info['blender']}")
    check(snow_buildup.bl_info["category"] == "Physics", "category")
    print(f"     snowbuild {snowbuild.__version__} from {snowbuild.__file__}")


def test_engine_works_in_blender():
    snowbuild = native.load()
    level_set = snowbuild.scan_convert([_support.box_mesh(snowbuild, "box", (0, 0, 0), (1, 1, 1))], 0.1)
    volume = level_set.volume()
    check(abs(volume - 1.0) < 0.02, f"unit box volume {volume}")


def test_version_mismatch_is_refused():
    try:
        native.check_version("0.2.0", (0, 1, 0), "/somewhere")
    except native.NativeModuleError as error:
        check("0.2.0" in str(error) and "0.1.0" in str(error), f"message: {error}")
    else:
        raise AssertionError("a 0.2.0 engine was accepted by a 0.1.0 add-on")
    native.check_version("0.1.0.dev2", (0, 1, 0))


def test_register_unregister():
    snow_buildup.register()
    try:
        check(hasattr(bpy.types, "SNOW_BUILDUP_OT_convert_selected"), "operator class not registered")
        check(f"snowbuild {native.load().__version__} from" in native.status(), native.status())
    finally:
        snow_buildup.unregister()
    check(not hasattr(bpy.types, "SNOW_BUILDUP_OT_convert_selected"), "operator class still registered")


_support.run(
    test_version_matches_bl_info,
    test_engine_works_in_blender,
    test_version_mismatch_is_refused,
    test_register_unregister,
)
