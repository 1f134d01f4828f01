"""The benchmark harness: the paper's four scenes (its Table 2 settings) timed stage by stage.

    python3 bench/bench.py --out out/bench [--scenes fig9,fig12] [--frames 25] [--no-speedup]
                           [--scaling 64,128,256,512 | --no-scaling] [--no-micro] [--no-peer]

(PYTHONPATH holding the build's python directory, as scripts/bench.sh sets it.) The benchmark tool lives
outside the shipped package: bench/'s modules import each other as top-level modules (``microbench``,
``peer``), which works because a script's own directory comes first on sys.path; other code that imports
them puts bench/ itself on sys.path.

Four parts, each written into bench.md (Markdown) and bench.json:

* the paper's four scenes (Table 2 settings), each in a child process (so its peak memory is its own), on
  all threads and, for the speed-up ratio, again on one; a top-down snow-depth picture per scene;
* scaling: the bunny scene at several resolutions (same packages, same snowfall), time per deposit and
  per frame, and how much of the band each re-initialization touches;
* the Google Benchmark micro-benchmarks of the inner operations (bench/microbench.py);
* the peer: Blender's Real Snow beside ours on the bunny and a slab on legs (bench/peer.py).

Timings live here, never in pass/fail tests.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tarfile
import time

import numpy as np

import snowbuild
from snowbuild.analysis import snow_depth_map
from snowbuild.images import write_depth_png
from snowbuild.meshio import read_mesh
from snowbuild.scene import box_mesh, sphere_mesh

CGAL_DATA = "/usr/share/doc/libcgal-dev/data.tar.gz"  # Debian's libcgal-demo: real scanned meshes


def _mesh(name, verts, tris=None, quads=None):
    return snowbuild.Mesh(name, np.asarray(verts, float), tris, quads)


def _placed(v, t, q, centre=(0.0, 0.0, 0.0), name="box"):
    return _mesh(name, v + np.asarray(centre), t if len(t) else None, q if len(q) else None)


def scan_model(member: str, cache: str, height: float, y_up: bool = True):
    """A mesh from CGAL's data set, Z up, scaled to @height, standing on z = 0 centred on the origin."""
    path = os.path.join(cache, os.path.basename(member))
    if not os.path.exists(path):
        os.makedirs(cache, exist_ok=True)
        with tarfile.open(CGAL_DATA) as tar:
            with tar.extractfile(member) as src, open(path, "wb") as dst:
                dst.write(src.read())
    v, t, q = read_mesh(path)
    if y_up:  # the scans are Y up; turn them Z up
        v = v[:, [0, 2, 1]] * np.array([1.0, -1.0, 1.0])
    lo, hi = v.min(axis=0), v.max(axis=0)
    v = (v - [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]) * (height / (hi[2] - lo[2]))
    return v, t, q


def scene_fig9(cache, temperature=-2.0):
    v, t, q = sphere_mesh(1.0, 192)
    return [_placed(v, t, q, name="sphere")], dict(voxel_size=2.2 / 128, radius=0.05, temperature=temperature,
                                                     snowfall=0.02), 1.5 * 3600


def scene_fig10(cache):
    v, t, q = scan_model("data/meshes/bunny00.off", cache, 0.8)
    pv, pt, pq = box_mesh(1.2, 1.2, 0.05)
    meshes = [_mesh("bunny", v, t if len(t) else None, q if len(q) else None), _placed(pv, pt, pq, (0, 0, -0.025), "plane")]
    return meshes, dict(voxel_size=1.2 / 128, radius=0.10, temperature=-5.0, snowfall=0.03), 3 * 3600


def scene_fig11(cache):
    v, t, q = scan_model("data/meshes/armadillo.off", cache, 0.2)
    pv, pt, pq = box_mesh(0.3, 0.3, 0.01)
    meshes = [_mesh("armadillo", v, t if len(t) else None, q if len(q) else None), _placed(pv, pt, pq, (0, 0, -0.005), "plane")]
    return meshes, dict(voxel_size=0.3 / 256, radius=0.02, temperature=-5.0, snowfall=0.004), 4 * 3600


BUILDINGS = (((-2.5, -2.0, 1.0), (2.0, 2.0, 2.0)), ((1.0, 2.0, 0.75), (2.0, 2.5, 1.5)), ((2.5, -2.25, 1.25), (1.0, 1.5, 2.5)))


def scene_fig12(cache):
    pv, pt, pq = box_mesh(10.0, 10.0, 0.3)
    meshes = [_placed(pv, pt, pq, (0, 0, -0.15), "plane")]
    for i, (centre, size) in enumerate(BUILDINGS):
        v, t, q = box_mesh(*size)
        meshes.append(_placed(v, t, q, centre, f"building{i}"))
    return meshes, dict(voxel_size=10.0 / 128, radius=0.10, temperature=-3.0, snowfall=0.02, wind_speed=1.0,
                        wind_resolution=64), 4 * 3600


def scene_tiny(cache):
    pv, pt, pq = box_mesh(0.6, 0.6, 0.1)
    bv, bt, bq = box_mesh(0.2, 0.2, 0.2)
    return ([_placed(pv, pt, pq, (0, 0, -0.05), "plane"), _placed(bv, bt, bq, (0, 0, 0.1), "box")],
            dict(voxel_size=0.03, radius=0.05, temperature=-5.0, snowfall=0.02, wind_speed=0.5,
                 wind_resolution=16), None)


SCENES = {"fig9": scene_fig9, "fig10": scene_fig10, "fig11": scene_fig11, "fig12": scene_fig12,
          "tiny": scene_tiny}
STAGES = ("scan", "wind", "trace", "deposit", "reinit", "mesh", "write")  # "mesh" includes the snow layer


def run_scene(name: str, frames: int, threads: int, out: str, cache: str, resolution: int = 0) -> dict:
    """Run one scene in this process and return its record; @resolution > 0 overrides the scene's voxel
    size (so many voxels across its 128-voxel extent), for the scaling runs."""
    meshes, values, paper_seconds = SCENES[name](cache)
    if resolution:
        values["voxel_size"] *= 128.0 / resolution
    snowbuild.set_thread_count(threads)
    settings = snowbuild.BuildupSettings()
    for key, value in values.items():
        if key != "voxel_size":
            setattr(settings, key, value)
    dx = values["voxel_size"]
    times = dict.fromkeys(STAGES, 0.0)
    start = time.perf_counter()
    solid = snowbuild.scan_convert(meshes, dx, half_width=snowbuild.required_half_width(settings.radius, dx))
    times["scan"] = time.perf_counter() - start
    sim = snowbuild.Simulation(solid, settings)
    deposits = batches = reinit_voxels = 0
    frame_seconds = []
    for _ in range(frames):
        stats = sim.run_frame()
        deposits += stats["deposits"]
        batches += stats["batches"]
        reinit_voxels += stats["reinit_voxels"]
        frame_seconds.append(stats["time_total"])
        for stage in ("wind", "trace", "deposit", "reinit"):
            times[stage] += stats[f"time_{stage}"]
        times["trace"] += stats["time_emit"]
    t0 = time.perf_counter()
    snow = sim.snow_layer()
    layer_seconds = time.perf_counter() - t0
    verts, _ = snow.to_mesh(adaptivity=0.0)
    times["mesh"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    snowbuild.write_vdb(os.path.join(out, f"{name}.vdb"), [sim.surface, sim.solid, snow], {"frame": frames})
    times["write"] = time.perf_counter() - t0
    total = time.perf_counter() - start
    (lo, hi) = solid.bounds()
    xs = np.linspace(lo[0], hi[0], 160)
    ys = np.linspace(lo[1], hi[1], 160)
    depth = snow_depth_map(sim.surface, sim.solid, xs, ys, (lo[2] - dx, hi[2] + 1.0), dx / 2)
    write_depth_png(os.path.join(out, f"{name}.png"), depth, scale=3)
    band = sim.surface.active_voxel_count
    return {"scene": name, "frames": frames, "threads": threads, "voxel_size": dx,
            # the requested resolution of a scaling run; else the voxels across the objects and their band
            "resolution": resolution or round(max(h - l for l, h in zip(lo, hi)) / dx), "radius": settings.radius,
            "temperature": settings.temperature, "snowfall": settings.snowfall, "wind_speed": settings.wind_speed,
            "seconds": total, "stages": times, "deposits": deposits, "deposits_per_second": deposits / max(total, 1e-9),
            "active_voxels": band, "snow_vertices": int(len(verts)),
            "half_width": sim.solid.half_width, "snow_layer_voxels": snow.active_voxel_count,
            "snow_layer_seconds": layer_seconds,
            "seconds_per_frame": sum(frame_seconds) / max(frames, 1),
            "seconds_per_deposit": (times["deposit"] + times["reinit"]) / max(deposits, 1),
            "reinit_batches": batches, "reinit_voxels_per_batch": reinit_voxels / max(batches, 1),
            "reinit_band_fraction": reinit_voxels / max(batches, 1) / max(band, 1),
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "paper_seconds": paper_seconds,
            "paper_ratio": (paper_seconds / total) if paper_seconds else None}


def _child(name, frames, threads, out, cache, resolution=0) -> dict:
    cmd = [sys.executable, os.path.abspath(__file__), "--child", name, "--frames", str(frames),
           "--threads", str(threads), "--out", out, "--cache", cache, "--resolution", str(resolution)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"scene {name} failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def table(records: list[dict]) -> str:
    head = ("| scene | res | r (m) | frames | threads | total (s) | " + " | ".join(STAGES) +
            " | deposits/s | active voxels | peak MB | paper | paper / ours | 2 / 1 threads |")
    rows = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in records:
        paper = f"{r['paper_seconds'] / 3600:.1f} h" if r["paper_seconds"] else "–"
        ratio = f"{r['paper_ratio']:.0f}×" if r["paper_ratio"] else "–"
        speedup = f"{r['speedup']:.2f}×" if r.get("speedup") else "–"
        rows.append(f"| {r['scene']} | {r['resolution']}³ | {r['radius']:g} | {r['frames']} | {r['threads']} | "
                    f"{r['seconds']:.2f} | " + " | ".join(f"{r['stages'][s]:.2f}" for s in STAGES) +
                    f" | {r['deposits_per_second']:.0f} | {r['active_voxels']} | {r['peak_rss_mb']:.0f} | "
                    f"{paper} | {ratio} | {speedup} |")
    return "\n".join(rows) + "\n"


def scaling_table(records: list[dict]) -> str:
    head = ("| bunny | half width (voxels) | frames | deposits | per frame (s) | trace · deposit · re-init a frame (s) | "
            "per deposit (ms) | band voxels | re-init voxels per batch | of the band | snow layer voxels | "
            "snow layer + mesh (s) | peak MB |")
    rows = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in records:
        per_frame = " · ".join(f"{r['stages'][k] / max(r['frames'], 1):.3f}" for k in ("trace", "deposit", "reinit"))
        rows.append(f"| {r['resolution']}³ | {r['half_width']:.0f} | {r['frames']} | {r['deposits']} | "
                    f"{r['seconds_per_frame']:.3f} | {per_frame} | {1e3 * r['seconds_per_deposit']:.2f} | {r['active_voxels']} | "
                    f"{r['reinit_voxels_per_batch']:.0f} | {100 * r['reinit_band_fraction']:.2f}% | "
                    f"{r['snow_layer_voxels']} | {r['stages']['mesh']:.2f} | {r['peak_rss_mb']:.0f} |")
    return "\n".join(rows) + "\n"


def _micro(out: str, binary: str | None) -> tuple[list[dict], str]:
    import microbench  # a sibling module (bench/ is on sys.path)
    try:
        records = microbench.run(binary or microbench.default_binary(), out)
    except RuntimeError as e:
        return [], f"not run: {e}\n"
    return records, microbench.table(records)


def _peer(out: str, blender: str) -> tuple[list[dict], str]:
    import peer  # a sibling module (bench/ is on sys.path)
    try:
        records = peer.run(os.path.join(out, "peer"), blender=blender)
    except RuntimeError as e:
        return [], f"not run: {e}\n"
    return records, peer.table(records)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="bench/bench.py", description=__doc__.split("\n")[0])
    p.add_argument("--out", default="out/bench")
    p.add_argument("--scenes", default="fig9,fig10,fig11,fig12")
    p.add_argument("--frames", type=int, default=25)
    p.add_argument("--threads", type=int, default=0, help="threads of the main run (0 = all cores)")
    p.add_argument("--no-speedup", action="store_true", help="skip the one-thread run")
    p.add_argument("--cache", default=None, help="where extracted meshes are kept")
    p.add_argument("--scaling", default="64,128,256,512", help="bunny resolutions of the scaling runs")
    p.add_argument("--scaling-frames", type=int, default=10)
    p.add_argument("--no-scaling", action="store_true")
    p.add_argument("--no-micro", action="store_true", help="skip the Google Benchmark micro-benchmarks")
    p.add_argument("--micro-binary", default=None, help="the snow_micro_bench binary (default: found)")
    p.add_argument("--no-peer", action="store_true", help="skip Real Snow beside ours in Blender")
    p.add_argument("--blender", default=os.environ.get("BLENDER", "blender"))
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    p.add_argument("--resolution", type=int, default=0, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    out = os.path.abspath(args.out)
    cache = args.cache or os.path.join(out, "meshes")
    os.makedirs(out, exist_ok=True)
    if args.child:
        print(json.dumps(run_scene(args.child, args.frames, args.threads, out, cache, args.resolution)))
        return 0
    threads = args.threads or os.cpu_count() or 1
    records = []
    for name in args.scenes.split(","):
        if name not in SCENES:
            p.error(f"unknown scene {name!r}; scenes: {', '.join(SCENES)}")
        record = _child(name, args.frames, threads, out, cache)
        if not args.no_speedup and threads > 1:
            single = _child(name, args.frames, 1, out, cache)
            record["speedup"] = single["seconds"] / record["seconds"]
            record["single_thread_seconds"] = single["seconds"]
        records.append(record)
        print(f"{name}: {record['seconds']:.2f} s on {threads} threads"
              + (f", {record['speedup']:.2f}x faster than on 1" if record.get("speedup") else ""), flush=True)
    text = table(records)
    report = {"scenes": records}
    md = ["# Snow Buildup benchmark\n", "## The paper's scenes\n",
          "Stage times in seconds; the paper's times are Table 2 (one 2.0 GHz core).\n", text]
    if not args.no_scaling:
        scaling = []
        for n in (int(v) for v in args.scaling.split(",") if v):
            scaling.append(_child("fig10", args.scaling_frames, threads, out, cache, n))
            print(f"bunny {n}^3: {scaling[-1]['seconds_per_frame']:.3f} s per frame, "
                  f"{scaling[-1]['peak_rss_mb']:.0f} MB peak", flush=True)
        report["scaling"] = scaling
        md += ["\n## Scaling (the bunny scene, r = 0.10 m)\n",
               "Per deposit: deposit and re-initialization time over deposits. A re-initialization covers "
               "the voxels a full buffer of deposits changed (plus their neighbours), not the band; the snow "
               "layer (what is meshed and written) keeps only the leaves with snow and their neighbours.\n",
               scaling_table(scaling)]
    if not args.no_micro:
        report["micro"], micro_md = _micro(out, args.micro_binary)
        md += ["\n## Inner operations (Google Benchmark, medians of 3)\n", micro_md]
    if not args.no_peer:
        report["peer"], peer_md = _peer(out, args.blender)
        md += ["\n## Peer: Blender's Real Snow\n", peer_md]
    with open(os.path.join(out, "bench.md"), "w") as f:
        f.write("\n".join(md))
    with open(os.path.join(out, "bench.json"), "w") as f:
        json.dump(report, f, indent=1)
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
