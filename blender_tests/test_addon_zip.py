"""The built add-on zip (build/snow_buildup-*.zip): its manifest, its bundled libraries, its engine loading
without the system's copies of them, and the add-on enabling from its own folder in Blender."""

import ast
import glob
import importlib.machinery
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
import zipfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402
from _support import check  # noqa: E402
import test_addon_bundle as bundle  # noqa: E402  (its import leaves the checkout's engine off sys.path)

PROBE = os.path.join(_support.HERE, "_bundled_engine_probe.py")
# What the zip may leave to the system (the list): glibc, libstdc++, libgcc_s and libm.
SYSTEM = {"libc.so.6", "libm.so.6", "libdl.so.2", "libpthread.so.0", "librt.so.1", "ld-linux-x86-64.so.2",
          "libstdc++.so.6", "libgcc_s.so.1"}
# Hidden by the bind mount (Debian 12's merged /usr makes the second the first).
HIDDEN_DIRS = ("/usr/lib/x86_64-linux-gnu", "/lib/x86_64-linux-gnu")
_unzipped = {}


def _zip_path():
    """SNOW_BUILDUP_ZIP, else the newest build/snow_buildup-*.zip if it is newer than the add-on sources."""
    if os.environ.get("SNOW_BUILDUP_ZIP"):
        return os.environ["SNOW_BUILDUP_ZIP"]
    zips = sorted(glob.glob(os.path.join(_support.REPO, "build", "snow_buildup-*.zip")), key=os.path.getmtime)
    return zips[-1] if zips and os.path.getmtime(zips[-1]) >= bundle._newest_source_mtime() else None


def _scripts():
    """A scripts folder whose addons/ holds the unzipped zip, as Preferences > Add-ons > Install leaves it;
    None (and a line saying so) without a zip."""
    if "scripts" not in _unzipped:
        path = _zip_path()
        if path is None:
            print("     skipped: no build/snow_buildup-*.zip newer than the add-on sources (build target addon_zip)")
            _unzipped["scripts"] = None
        else:
            scripts = os.path.join(bundle.STAGE, "zip")
            with zipfile.ZipFile(path) as archive:
                archive.extractall(os.path.join(scripts, "addons"))
            print(f"     {path}: {os.path.getsize(path) / 1e6:.1f} MB")
            _unzipped["scripts"] = scripts
    return _unzipped["scripts"]


def _engine_dir(scripts):
    return os.path.join(scripts, "addons", "snow_buildup", "snowbuild")


def _dynamic(path):
    """{tag: [values]} of an ELF file's NEEDED, SONAME and RUNPATH entries, from readelf -d."""
    out = subprocess.run(["readelf", "-d", path], capture_output=True, text=True, check=True).stdout
    entries = {"NEEDED": [], "SONAME": [], "RUNPATH": [], "RPATH": []}
    for tag, value in re.findall(r"\((NEEDED|SONAME|RUNPATH|RPATH)\)\s+[^\[]*\[([^\]]*)\]", out):
        entries[tag].append(value)
    return entries


def _bundled(engine):
    """[(bundled file, original soname, Debian package)] from the zip's libs/BUNDLED.txt."""
    with open(os.path.join(engine, "libs", "BUNDLED.txt")) as listing:
        return [tuple(line.split()[:3]) for line in listing if line.strip() and not line.startswith("#")]


def _bl_info(source):
    """bl_info from __init__.py's text, without importing it."""
    for node in ast.parse(source).body:
        if isinstance(node, ast.Assign) and [getattr(t, "id", None) for t in node.targets] == ["bl_info"]:
            return ast.literal_eval(node.value)
    raise AssertionError("no bl_info in __init__.py")


def _terse(text):
    """Blender's strict check of a tagline or a permission's reason (blender_ext.py, which 'extension
    validate' runs): at most 64 characters, no surrounding space, ending in a letter, digit or bracket."""
    return 0 < len(text) <= 64 and text == text.strip() and (text[-1].isalnum() or text[-1] in ")]}")


def test_manifest():
    """One zip for both: Blender 4.2+ installs it as an extension from blender_manifest.toml (found at the
    root or in the zip's one top-level folder), 3.4 as a legacy add-on from bl_info."""
    path = _zip_path()
    if path is None:
        print("     skipped: no zip")
        return
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
        check({n.split("/")[0] for n in names} == {"snow_buildup"}, f"top-level entries: {names[:5]}")
        manifests = [n for n in names if n.endswith("blender_manifest.toml")]
        check(manifests == ["snow_buildup/blender_manifest.toml"], f"manifests: {manifests}")
        manifest = tomllib.loads(archive.read(manifests[0]).decode())
        bl_info = _bl_info(archive.read("snow_buildup/__init__.py").decode())
    with open(os.path.join(_support.REPO, "pyproject.toml"), "rb") as f:
        project_version = tomllib.load(f)["project"]["version"]
    version = ".".join(map(str, bl_info["version"]))
    check(manifest["version"] == version == project_version,
          f"manifest {manifest['version']}, bl_info {version}, pyproject.toml {project_version}")
    check(bl_info["blender"] == (3, 4, 0), f"bl_info blender {bl_info['blender']}")
    expected = {"schema_version": "1.0.0", "id": "snow_buildup", "type": "add-on", "name": bl_info["name"],
                "blender_version_min": "4.2.0", "platforms": ["linux-x64"]}
    for key, value in expected.items():
        check(manifest.get(key) == value, f"manifest {key} = {manifest.get(key)!r}, expected {value!r}")
    check(manifest["maintainer"].strip(), "no maintainer")
    check(manifest["license"] and all(s.startswith("SPDX:") for s in manifest["license"]), manifest["license"])
    check(_terse(manifest["tagline"]), f"tagline {manifest['tagline']!r}")
    check(isinstance(manifest["permissions"], dict) and set(manifest["permissions"]) <= {"files", "network"}
          and all(_terse(reason) for reason in manifest["permissions"].values()), manifest["permissions"])
    print(f"     blender_manifest.toml {manifest['version']}, parsed with tomllib")


def test_bundled_libraries():
    """The module needs only the system's glibc, libstdc++ and libgcc_s and its own copies of the rest,
    found through its run path; each copy names only the system's libraries and the other copies."""
    scripts = _scripts()
    if scripts is None:
        return
    engine = _engine_dir(scripts)
    modules = glob.glob(os.path.join(engine, "_core*.so"))
    check(len(modules) == 1, f"modules: {modules}")
    # The ABI is CPython 3.11's: a Blender whose Python is another version cannot import it.
    check(os.path.basename(modules[0]).endswith(tuple(importlib.machinery.EXTENSION_SUFFIXES)), modules[0])
    check(os.path.basename(modules[0]) == "_core.cpython-311-x86_64-linux-gnu.so", modules[0])
    bundled = _bundled(engine)
    names = {name for name, _, _ in bundled}
    originals = {original for _, original, _ in bundled}
    for expected in ("libopenvdb.so.10.0", "libtbb.so.12", "libImath-3_1.so.29", "libblosc.so.1",
                     "libboost_iostreams.so.1.74.0", "liblog4cplus-2.0.so.3", "libz.so.1", "libtbbmalloc.so.2"):
        check(expected in originals, f"{expected} is not bundled: {sorted(originals)}")
    check(not originals & SYSTEM, f"system libraries bundled: {originals & SYSTEM}")
    module = _dynamic(modules[0])
    check(module["RUNPATH"] == ["$ORIGIN/libs"] and not module["RPATH"], f"module: {module}")
    check(set(module["NEEDED"]) <= SYSTEM | names, f"module needs {set(module['NEEDED']) - SYSTEM - names}")
    # Every copy a direct DT_NEEDED of the module (so all load from its run path), but libtbbmalloc, which
    # libtbb opens from its own directory.
    check(names - set(module["NEEDED"]) == {"libtbbmalloc.so.2"}, f"not needed: {names - set(module['NEEDED'])}")
    size = 0
    for name, original, package in bundled:
        path = os.path.join(engine, "libs", name)
        size += os.path.getsize(path)
        entries = _dynamic(path)
        check(entries["SONAME"] == [name], f"{name}: soname {entries['SONAME']}")
        check(set(entries["NEEDED"]) <= SYSTEM | names, f"{name} needs {set(entries['NEEDED']) - SYSTEM - names}")
        check(os.path.isfile(os.path.join(engine, "libs", "licenses", f"{package}.copyright")), f"{package}: licence")
    print(f"     {len(bundled)} libraries, {size / 1e6:.1f} MB unzipped: {' '.join(sorted(names))}")


def _soname(path):
    return (_dynamic(path)["SONAME"] or [os.path.basename(path)])[0]


def _needed_by_python():
    out = subprocess.run(["ldd", "/usr/bin/python3"], capture_output=True, text=True, check=True).stdout
    return {line.split()[0] for line in out.splitlines() if "=>" in line}


def _probe(command, scripts, mode, sonames=()):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("LD_", "PYTHON"))}
    run = subprocess.run(command + ["/usr/bin/python3", "-I", PROBE, os.path.join(scripts, "addons", "snow_buildup"),
                                    mode, *sonames], capture_output=True, text=True, timeout=60, env=env)
    check(run.returncode == 0 and run.stdout.strip(), f"probe {mode}: exit {run.returncode}\n{run.stdout}{run.stderr}")
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_engine_loads_with_system_libraries_hidden():
    """The unzipped engine loads and snows in /usr/bin/python3 with the system's copies of the bundled
    libraries hidden: the proof that the zip needs no OpenVDB, TBB, Boost, Blosc, Imath or log4cplus.

    As root, in a private mount namespace (unshare), a directory holding only what the test process
    needs is bind-mounted over /usr/lib/x86_64-linux-gnu (/lib/x86_64-linux-gnu is the same directory on
    Debian 12): glibc, libstdc++, libgcc_s, and the libraries that /usr/bin/python3, numpy and ctypes load,
    as a first run of the probe without the engine measures them. Of the bundled libraries' originals only
    libz.so.1 stays visible, because /usr/bin/python3 itself links it; the engine's copy, sb_z.so.1, is
    loaded beside it. The probe checks that the dynamic linker finds none of the others, imports the
    engine from the unzipped add-on and runs one frame of snow. This runs plain Python, not Blender:
    Debian's Blender links libopenvdb, libtbb, Boost, Blosc, Imath, log4cplus and zlib itself, so it
    cannot start with them hidden (test_built_zip loads the same zip in Blender, libraries present).
    Skipped, saying why, when not root or when unshare or the bind mount fails.
    """
    scripts = _scripts()
    if scripts is None:
        return
    if os.geteuid() != 0:
        print("     skipped: not root (a private mount namespace needs root)")
        return
    unshare = shutil.which("unshare")
    if unshare is None or shutil.which("mount") is None:
        print("     skipped: no unshare or mount (util-linux)")
        return
    engine = _engine_dir(scripts)
    bundled = _bundled(engine)
    originals = sorted({original for _, original, _ in bundled})
    hidden_dirs = []
    for d in HIDDEN_DIRS:
        if os.path.isdir(d) and not any(os.path.samefile(d, h) for h in hidden_dirs):
            hidden_dirs.append(d)

    # What the test process needs from the hidden directories, measured without the engine, and the
    # system libraries the engine is allowed.
    discover = _probe([], scripts, "discover")["mapped"]
    module = glob.glob(os.path.join(engine, "_core*.so"))[0]
    ldd = subprocess.run(["ldd", module], capture_output=True, text=True, check=True).stdout
    allowed = [line.split("=>")[1].split(" (")[0].strip() for line in ldd.splitlines()
               if "=>" in line and line.split()[0] in SYSTEM]
    keep = {}
    for path in discover + allowed:
        if any(os.path.realpath(path).startswith(os.path.realpath(d) + "/") for d in hidden_dirs):
            keep[_soname(path)] = path
    visible = sorted(set(keep) & set(originals))
    check(set(visible) <= _needed_by_python(), f"kept for the test process, not for /usr/bin/python3: {visible}")
    print(f"     kept {len(keep)} libraries the test process needs; of the bundled ones' originals, "
          f"{visible} (for /usr/bin/python3 itself)")

    lib = tempfile.mkdtemp(prefix="snow_hidden_libs_", dir=bundle.STAGE)
    os.chmod(lib, 0o755)
    for soname, path in keep.items():
        shutil.copy(path, os.path.join(lib, soname))  # with its mode: ld-linux must stay executable
    binds = " && ".join(f'mount --bind "$1" {d}' for d in hidden_dirs)
    preflight = subprocess.run([unshare, "--mount", "--propagation", "private", "--", "/bin/sh", "-c", binds,
                                "sh", lib], capture_output=True, text=True, timeout=30)
    if preflight.returncode != 0:
        print(f"     skipped: no private mount namespace with a bind mount here: {preflight.stderr.strip()}")
        return
    command = [unshare, "--mount", "--propagation", "private", "--", "/bin/sh", "-c",
               f'{binds} && shift && exec "$@"', "sh", lib]
    report = _probe(command, scripts, "engine", originals)

    check(report["loadable"] == visible, f"the dynamic linker still finds {report['loadable']} (only {visible} kept)")
    check(report["engine"].startswith(engine + os.sep), f"engine from {report['engine']}")
    # 0.03 m of snowfall over the 1 m^2 slab: 0.03 m^3, the emitter's footprint rounding it by a few %.
    added = report["volume_added"]
    check(0.024 < added < 0.036, f"one frame added {added} m^3 of snow (0.03 expected)")
    for name, _, _ in bundled:  # every copy mapped from the zip, libtbbmalloc (TBB's allocator) too
        check(os.path.join(engine, "libs", name) in report["mapped"], f"{name} not mapped: {report['mapped']}")
    for path in report["mapped"]:
        check(path.startswith((engine + os.sep, "/usr/lib/python3")) or (
            os.path.dirname(path) in hidden_dirs and os.path.basename(path) in keep), f"mapped {path}")
    print(f"     snowbuild {report['version']} with the system's copies hidden: one frame added "
          f"{added:.4f} m^3 of snow ({report['volume_emitted']:.4f} m^3 emitted)")


def test_built_zip():
    """Enables from its own folder in Blender and converts, accumulates, reloads with its bundled engine."""
    scripts = _scripts()
    if scripts is None:
        return
    bundle._enable_and_convert(scripts)
    # Debian's Blender links the system's libopenvdb.so.10.0 itself; the engine still loads its own copies.
    with open("/proc/self/maps") as maps:
        mapped = {line.split()[-1] for line in maps}
    ours = os.path.join(_engine_dir(scripts), "libs", "sb_openvdb.so.10.0")
    check(ours in mapped, f"{ours} is not mapped")


try:
    _support.run(test_manifest, test_bundled_libraries, test_engine_loads_with_system_libraries_hidden,
                 test_built_zip)
finally:
    shutil.rmtree(bundle.STAGE, ignore_errors=True)
