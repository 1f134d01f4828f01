"""snowbuild.estimate: what a bake will cost, from a probe at a coarser voxel size, against real runs; and
how the bake and the command line report it."""

import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import snowbuild
from snowbuild import bake, estimate
from snowbuild import scene as sc

from conftest import box, plane

HERE = os.path.dirname(os.path.abspath(__file__))
SCENE = os.path.join(HERE, "data", "box_on_plane.json")
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))


def plane_and_box(ground, crate):
    """A ground plane of ``ground`` metres with a ``crate``-metre cube on it, as the issue's scene is."""
    v, q = plane(ground)
    bv, bq = box((-crate / 2, -crate / 2, 0.0), (crate / 2, crate / 2, crate))
    return [snowbuild.Mesh("ground", v, None, q), snowbuild.Mesh("crate", bv, None, bq)]


def actual_run(meshes, settings):
    """(active voxels, scan seconds, frame 1 seconds, packages emitted, bytes of the solid) of the real
    thing."""
    half_width = bake.band_half_width(settings["radius"], settings["voxel_size"])
    t0 = time.perf_counter()
    solid = snowbuild.scan_convert(meshes, settings["voxel_size"], half_width)
    scan_s = time.perf_counter() - t0
    sim = snowbuild.Simulation(solid, sc.buildup_settings(settings))
    t0 = time.perf_counter()
    stats = sim.run_frame()
    return solid.active_voxel_count, scan_s, time.perf_counter() - t0, stats["emitted"], solid.memory_bytes


# Two small sizes of the scene (a plane with a cube), with packages of one and two voxels: each is
# big enough (1-3 million voxels) for the probe to be a real extrapolation, at 2x and 4x the voxel size.
@pytest.mark.parametrize("ground, crate, radius, probe_voxels", [(16.0, 3.0, 0.05, estimate.PROBE_VOXELS),
                                                                 (24.0, 4.0, 0.10, 150_000)])
def test_estimate_against_a_real_run(ground, crate, radius, probe_voxels):
    meshes = plane_and_box(ground, crate)
    settings = sc.validate_settings({"voxel_size": 0.05, "radius": radius, "snowfall": 0.01, "frames": 4})
    est = estimate.estimate_bake(meshes, settings, probe_voxels=probe_voxels)
    voxels, scan_s, frame_s, emitted, grid_bytes = actual_run(meshes, settings)
    print(f"\n{ground} m: {est.summary()}\n  actual: {voxels} voxels, scan {scan_s:.2f} s, frame {frame_s:.2f} s, "
          f"{emitted} packages; probe took {est.probe_seconds:.2f} s")
    assert est.probe_voxel_size >= 2 * 0.05  # a probe, not the bake's own scan
    assert est.voxels == pytest.approx(voxels, rel=0.3)
    assert est.packages == pytest.approx(emitted, rel=0.1)
    # Times: the issue asks for the right order of magnitude (a factor of 3), not a stopwatch.
    assert scan_s / 3 <= est.scan_seconds <= 3 * scan_s
    assert frame_s / 3 <= est.frame_seconds <= 3 * frame_s
    assert est.memory_bytes == pytest.approx(estimate.FRAME_GRIDS * grid_bytes, rel=0.3)
    assert est.total_seconds == pytest.approx(est.scan_seconds + 4 * est.frame_seconds)


def test_a_small_scene_is_timed_on_its_own_scan_conversion():
    meshes = plane_and_box(1.0, 0.3)
    settings = sc.validate_settings({"voxel_size": 0.04, "radius": 0.05, "snowfall": 0.02, "frames": 2})
    est = estimate.estimate_bake(meshes, settings)
    half_width = bake.band_half_width(0.05, 0.04)
    assert est.probe_voxel_size == 0.04
    assert est.voxels == snowbuild.scan_convert(meshes, 0.04, half_width).active_voxel_count
    assert est.large_reasons(30.0, 2**31) == []
    assert est.large_reasons(0.0, 2**31) != []


def test_a_bake_starts_from_the_estimates_own_scan_conversion(tmp_path, monkeypatch):
    # A small scene's probe is the bake's own scan conversion: the bake starts from it (frame 0 takes no
    # time to speak of) and bakes the same snow as one that converts the scene itself. A coarser probe
    # keeps no grid.
    meshes = plane_and_box(1.0, 0.3)
    settings = sc.validate_settings({"voxel_size": 0.04, "radius": 0.05, "snowfall": 0.02, "frames": 2,
                                     "seed": 3})
    est = estimate.estimate_bake(meshes, settings)
    assert est.solid is not None and est.probe_voxel_size == 0.04
    surfaces = []
    for name, given in (("reused", est), ("fresh", None)):
        steps = []
        with monkeypatch.context() as patched:
            if given is not None:  # the scene is not converted again
                patched.setattr(bake._core, "scan_convert", lambda *a, **k: pytest.fail("scan-converted again"))
            bake.Bake(meshes, settings, str(tmp_path / name), digest="d", estimate=given,
                      progress=steps.append).run(1, 2)
        scan = next(p for p in steps if p.kind == "frame" and p.frame == 0)
        print(f"{name}: frame 0 (the scan) {scan.seconds:.3f} s")
        grids, _ = snowbuild.read_vdb(str(tmp_path / name / "snow_0002.vdb"))
        surfaces.append(grids["surface"])
    pts = np.random.default_rng(1).uniform([-0.5, -0.5, -0.05], [0.5, 0.5, 0.4], size=(20000, 3))
    assert surfaces[0].active_voxel_count == surfaces[1].active_voxel_count
    assert np.array_equal(surfaces[0].sample(pts), surfaces[1].sample(pts))
    coarse = estimate.estimate_bake(plane_and_box(16.0, 3.0), dict(settings, voxel_size=0.05))
    assert coarse.probe_voxel_size > 0.05 and coarse.solid is None


def test_the_probe_sheds_snow_off_faces_that_hold_none(monkeypatch):
    # The probe's frame, like the bake's, knows where snow may not stay (a block object's faces), at the
    # probe's own voxel size (the engine refuses a mask of another); before, it let snow rest on them.
    ground_v, ground_q = plane(16.0)
    crate_v, crate_q = box((-1.5, -1.5, 0.0), (1.5, 1.5, 3.0))
    meshes = [snowbuild.Mesh("ground", ground_v, None, ground_q),
              snowbuild.Mesh("crate", crate_v, None, crate_q, sticks=[0] * len(crate_q))]
    built = []
    real = snowbuild._core.no_stick_mask
    monkeypatch.setattr(snowbuild._core, "no_stick_mask",
                        lambda m, dx, **k: built.append(dx) or real(m, dx, **k))
    settings = sc.validate_settings({"voxel_size": 0.05, "radius": 0.05, "snowfall": 0.01, "frames": 4})
    est = estimate.estimate_bake(meshes, settings)
    assert est.probe_voxel_size > 0.05 and built == [est.probe_voxel_size]
    assert est.packages > 0 and est.frame_seconds > 0


def test_large_reasons_and_lines_carry_the_numbers():
    est = estimate.BakeEstimate(voxels=48_200_000, memory_bytes=int(2.5 * 2**30), scan_bytes=2**30,
                                budget_bytes=8 << 30, packages=190_986, scan_seconds=42.0, frame_seconds=150.0,
                                frames=24, voxel_size=0.05, probe_voxel_size=0.8, probe_seconds=0.4)
    assert est.large_reasons(30.0, 2 * 2**30) == ["scan conversion about 42 s", "about 2 min a frame",
                                                  "about 2.5 GiB of memory"]
    assert est.large_reasons(200.0, 4 * 2**30) == []
    text = "\n".join(est.lines())
    for fragment in ("Voxels: 48.2 million at 5 cm", "Memory: about 2.5 GiB", "Snow packages: 190,986 a frame",
                     "Scan conversion: about 42 s", "Each frame: about 2 min (24 frames: about 61 min in all)",
                     "a probe at 80 cm voxels"):
        assert fragment in text
    assert est.summary().startswith("estimate: 48.2 million voxels, about 2.5 GiB, 190,986 packages a frame")


def test_over_the_memory_budget_no_probe_and_the_scan_still_refuses():
    meshes = plane_and_box(100.0, 20.0)
    settings = sc.validate_settings({"voxel_size": 0.005, "radius": 0.05, "frames": 1})
    t0 = time.perf_counter()
    est = estimate.estimate_bake(meshes, settings)
    assert time.perf_counter() - t0 < 1.0  # nothing was probed (the timing is not the test; the figures are)
    assert est.over_budget and est.scan_seconds is None and est.frame_seconds is None
    assert "over the memory budget of 8.0 GiB" in est.note and est.summary().endswith(est.note)
    with pytest.raises(RuntimeError, match="over the memory budget"):
        snowbuild.scan_convert(meshes, 0.005, bake.band_half_width(0.05, 0.005))


def test_the_bake_reports_the_estimate_before_the_scan(tmp_path):
    reports = []
    scene = sc.load_scene(SCENE)
    result = bake.Bake.from_scene(scene, tmp_path, progress=reports.append, estimate=True).run(1, 1)
    assert result.written == [0, 1]
    kinds = [r.kind for r in reports]
    assert kinds[:2] == ["estimate", "scan"]
    assert reports[0].line().startswith("estimate: ") and "voxels" in reports[0].line()
    # A resume has no scan conversion, so no estimate.
    reports.clear()
    bake.Bake.from_scene(scene, tmp_path, progress=reports.append, estimate=True).run(1, 2)
    assert [r.kind for r in reports][0] == "resume" and "estimate" not in [r.kind for r in reports]


def test_the_command_line_prints_the_estimate_first(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "snowbuild", "run", SCENE, "--out", str(tmp_path), "--frames", "1"],
                          capture_output=True, text=True, env=ENV, timeout=60)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("estimate: ") and "packages a frame" in lines[0], lines
    assert lines[1].startswith("scan-converting"), lines


def test_scan_progress_only_grows():
    # Five objects, so the engine's percentage has several meshes to move through.
    meshes = plane_and_box(12.0, 2.0) + [snowbuild.Mesh(f"box{i}", *box_arrays(i)) for i in range(3)]
    interrupter = snowbuild.Interrupter()
    seen, done = [], threading.Event()

    def run():
        try:
            snowbuild.scan_convert(meshes, 0.03, 3.0, interrupter=interrupter)
        finally:
            done.set()
    worker = threading.Thread(target=run)
    worker.start()
    while not done.wait(0.002):
        seen.append(interrupter.percent)
    worker.join()
    assert interrupter.percent == 100
    assert all(b >= a for a, b in zip(seen, seen[1:])), seen
    assert len(set(seen)) >= 3, seen


def box_arrays(i):
    v, q = box((3.0 + i, 3.0, 0.0), (3.5 + i, 3.5, 0.5))
    return v, None, q


def test_a_thin_object_keeps_the_probe_fine_enough_to_see_it():
    # A 20 cm cube on an 8 m plane: the plane alone would size the probe at 16 cm voxels, under which the
    # cube is barely one voxel; the probe stays at 4 cm, five voxels across it.
    meshes = plane_and_box(8.0, 0.2)
    settings = sc.validate_settings({"voxel_size": 0.02, "radius": 0.02, "snowfall": 0.001, "frames": 1})
    assert estimate.probe_scale(meshes[:1], settings, 3.0, probe_voxels=20_000) == 8.0
    est = estimate.estimate_bake(meshes, settings, probe_voxels=20_000)
    assert est.probe_voxel_size == pytest.approx(0.04)
    assert np.isfinite(est.frame_seconds) and est.voxels > 0


def test_a_cancel_ends_the_bake_during_its_scan_conversion(tmp_path):
    # A scan conversion of a second or more; canceled a moment in, the bake returns at once (within 0.5 s,
    # the scan thread being left to stop at OpenVDB's next check) and writes nothing.
    meshes = plane_and_box(40.0, 6.0)
    interrupter = snowbuild.Interrupter()
    reports = []

    def cancel_soon(progress):
        reports.append(progress.kind)
        if progress.kind == "scan":
            threading.Timer(0.3, interrupter.cancel).start()
    job = bake.Bake(meshes, {"voxel_size": 0.05, "radius": 0.05, "frames": 1}, tmp_path, progress=cancel_soon,
                    interrupter=interrupter)
    t0 = time.perf_counter()
    result = job.run(1, 1)
    assert result.canceled and result.canceled_at == 0 and result.written == []
    assert time.perf_counter() - t0 < 0.3 + 0.5
    assert reports == ["scan", "canceled"]
    assert bake.cached_frames(tmp_path) == -1 and not [n for n in os.listdir(tmp_path) if n.startswith("snow_0")]
