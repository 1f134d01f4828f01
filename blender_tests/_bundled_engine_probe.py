"""Loads the engine of an unzipped add-on in plain Python and prints one JSON line of what happened.

    /usr/bin/python3 -I _bundled_engine_probe.py ADDON_DIR (discover | engine) [SONAME ...]

Run by test_addon_zip.py, once as it is (``discover``: only what this process needs without the engine,
numpy and the standard modules used here) and once in a mount namespace where the system's copies of
the bundled libraries are hidden (``engine``: which of the SONAMEs the dynamic linker still finds, then
the engine imported from ADDON_DIR/snowbuild and one frame of snow on a 1 m x 1 m slab). Both list the
shared objects mapped into the process. No bpy, and nothing from the checkout: -I keeps PYTHONPATH out.
"""

import ctypes
import json
import sys

import numpy as np


def mapped():
    with open("/proc/self/maps") as maps:
        return sorted({line.split()[-1] for line in maps if ".so" in line.split()[-1]})


def loadable(soname):
    try:
        ctypes.CDLL(soname)
    except OSError:
        return False
    return True


def one_frame(snowbuild):
    """Snow volume added by one frame of 0.03 m snowfall on a 1 m x 1 m slab, 0.2 m thick."""
    vertices = np.array([[x, y, z] for z in (-0.2, 0.0) for y in (-0.5, 0.5) for x in (-0.5, 0.5)])
    quads = np.array([[0, 2, 3, 1], [0, 1, 5, 4], [0, 4, 6, 2], [1, 3, 7, 5], [2, 6, 7, 3], [4, 5, 7, 6]])
    settings = snowbuild.BuildupSettings()
    settings.radius, settings.snowfall, settings.seed = 0.08, 0.03, 1
    voxel = 0.04
    solid = snowbuild.scan_convert([snowbuild.Mesh("slab", vertices, quads=quads)], voxel,
                                   half_width=snowbuild.required_half_width(settings.radius, voxel))
    sim = snowbuild.Simulation(solid, settings)
    before = sim.surface.volume()
    stats = sim.run_frame()
    return sim.surface.volume() - before, stats["volume_emitted"]


def main():
    addon_dir, mode, sonames = sys.argv[1], sys.argv[2], sys.argv[3:]
    report = {}
    if mode == "engine":
        report["loadable"] = [s for s in sonames if loadable(s)]  # before the engine maps its copies
        sys.path.insert(0, addon_dir)
        import snowbuild

        report["engine"] = snowbuild.__file__
        report["version"] = snowbuild.__version__
        report["volume_added"], report["volume_emitted"] = one_frame(snowbuild)
    report["mapped"] = mapped()
    print(json.dumps(report))


if __name__ == "__main__":
    main()
