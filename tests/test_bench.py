"""The benchmark harness runs (on a tiny scene); its timings are reported, never asserted. It lives in bench/,
outside the shipped package: neither build/python/snowbuild nor the add-on zip holds any of it."""

import json
import os
import subprocess
import sys
import zipfile

import snowbuild

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BENCH = os.path.join(REPO, "bench", "bench.py")
BENCH_MODULES = {"bench", "peer", "microbench"}  # bench/'s modules, which must not ship


def _bench(*args, timeout):
    return subprocess.run([sys.executable, BENCH, *args], capture_output=True, text=True, timeout=timeout)


def test_harness_writes_its_table_json_and_pictures(tmp_path):
    out = tmp_path / "bench"
    proc = _bench("--out", str(out), "--scenes", "tiny", "--frames", "2", "--scaling", "24,48",
                  "--scaling-frames", "1", "--no-micro", "--no-peer", timeout=300)
    assert proc.returncode == 0, proc.stderr
    report = json.loads((out / "bench.json").read_text())
    records = report["scenes"]
    assert [r["scene"] for r in records] == ["tiny"]
    r = records[0]
    assert r["frames"] == 2 and r["deposits"] > 0 and r["active_voxels"] > 0 and r["peak_rss_mb"] > 0
    assert set(r["stages"]) == {"scan", "wind", "trace", "deposit", "reinit", "mesh", "write"}
    assert r["stages"]["wind"] > 0  # the tiny scene has wind
    assert "| tiny |" in (out / "bench.md").read_text()
    # Scaling: the bunny at two resolutions; a finer grid has a wider band (in voxels) and more voxels.
    coarse, fine = report["scaling"]
    assert coarse["resolution"] < fine["resolution"] and coarse["frames"] == 1
    assert fine["half_width"] > coarse["half_width"] and fine["active_voxels"] > coarse["active_voxels"]
    assert 0.0 < fine["reinit_band_fraction"] <= 1.0 and fine["seconds_per_deposit"] > 0.0
    assert f"| {fine['resolution']}³ |" in (out / "bench.md").read_text()
    assert (out / "tiny.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert os.path.getsize(out / "tiny.vdb") > 0


def test_unknown_scene_is_an_error(tmp_path):
    proc = _bench("--out", str(tmp_path), "--scenes", "nope", timeout=60)
    assert proc.returncode == 2 and "unknown scene 'nope'" in proc.stderr


def _bench_files(names):
    # A module by any name form: bench.py, peer.pyi, __pycache__/microbench.cpython-311.pyc.
    return sorted(n for n in names if os.path.basename(n).split(".")[0] in BENCH_MODULES)


def test_the_shipped_package_holds_no_benchmark_code():
    package = os.path.dirname(os.path.abspath(snowbuild.__file__))  # <build>/python/snowbuild, as tested
    assert os.path.isfile(os.path.join(package, "scene.py")), package  # the product is there
    shipped = [os.path.relpath(os.path.join(d, f), package) for d, _, files in os.walk(package) for f in files]
    assert _bench_files(shipped) == [], f"benchmark code in {package}"


def test_the_addon_zip_holds_no_benchmark_code():
    build = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(snowbuild.__file__))))
    path = os.path.join(build, f"snow_buildup-{snowbuild.__version__}.zip")
    assert os.path.isfile(path), f"no add-on zip {path} (build target addon_zip)"
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    assert "snow_buildup/snowbuild/scene.py" in names  # the product is there
    assert _bench_files(names) == [], f"benchmark code in {path}"
