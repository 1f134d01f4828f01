"""A numbered VDB sequence shows file N at scene frame N, through the Volume to Mesh modifier."""

import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

_support.setup_paths()

import bpy  # noqa: E402
import numpy as np  # noqa: E402

from _support import check  # noqa: E402
from snow_buildup import convert, native, scene_import  # noqa: E402

DX = 0.05
OUT = tempfile.mkdtemp(prefix="snow_sequence_")
# File number -> half size of the box it holds. Starts at 0 (the unsnowed scene) and has a gap-free range.
HALF = {0: 0.2, 1: 0.3, 2: 0.45}


def _write_sequence(prefix):
    snowbuild = native.load()
    for frame, half in HALF.items():
        grids = convert.level_sets([_support.box_mesh(snowbuild, "box", (-half,) * 3, (half,) * 3)], DX)
        convert.write_level_sets(os.path.join(OUT, f"{prefix}_{frame:04d}.vdb"), grids, frame, DX, 3.0)
    # Neighbours that are not part of the sequence.
    open(os.path.join(OUT, f"{prefix}_12.vdb"), "w").close()
    open(os.path.join(OUT, "other_0005.vdb"), "w").close()


def _bbox_shown(mesher, frame):
    bpy.context.scene.frame_set(frame)
    return _support.world_bbox(mesher)


def test_sequence_range():
    _write_sequence("snow")
    check(scene_import.sequence_range(os.path.join(OUT, "snow_0001.vdb")) == (0, 2), "range")
    try:
        scene_import.sequence_range(os.path.join(OUT, "plain.vdb"))
    except ValueError as error:
        check("plain.vdb" in str(error), str(error))
    else:
        raise AssertionError("a file without a number started a sequence")


def test_file_number_is_scene_frame():
    _support.clear_scene()
    volume_object, mesher = scene_import.import_level_sets(
        os.path.join(OUT, "snow_0001.vdb"), name="Seq", grid_name="surface", sequence=True
    )
    volume = volume_object.data
    print(f"     frame_start {volume.frame_start}, duration {volume.frame_duration}, offset {volume.frame_offset}")
    for frame, half in list(HALF.items()) + [(5, HALF[2])]:  # past the end, the last file stays
        lo, hi = _bbox_shown(mesher, frame)
        shown, centre = (hi - lo) / 2, (hi + lo) / 2
        print(f"     scene frame {frame}: box half size {np.round(shown, 4)} (file holds {half})")
        check(np.abs(shown - half).max() < 0.01 * DX, f"frame {frame} shows half size {shown}, expected {half}")
        check(np.abs(centre).max() < 0.01 * DX, f"frame {frame}: box centred at {centre}")


try:
    _support.run(test_sequence_range, test_file_number_is_scene_frame)
finally:
    shutil.rmtree(OUT, ignore_errors=True)
