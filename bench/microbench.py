"""The engine's micro-benchmarks (native/bench, Google Benchmark) run and summarized from Python.

    python3 bench/microbench.py --out out/micro [--binary build/native/bench/snow_micro_bench]

``run()`` runs the ``snow_micro_bench`` binary with repetitions, keeps the median of each benchmark and
returns one record per benchmark; ``table()`` turns the records into a Markdown table. The binary's own
JSON is kept beside it as ``micro.json``. Timings live here, never in pass/fail tests. Pure Python: no
numpy, no bpy, and the native module is not used.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

BINARY_NAME = "snow_micro_bench"

# Keys of a Google Benchmark JSON entry that are not user counters.
_STANDARD_KEYS = {
    "name", "family_index", "per_family_instance_index", "run_name", "run_type", "repetitions",
    "repetition_index", "threads", "aggregate_name", "aggregate_unit", "iterations", "real_time",
    "cpu_time", "time_unit", "label", "error_occurred", "error_message", "big_o", "rms", "complexity_n",
}
_TO_MICROSECONDS = {"ns": 1e-3, "us": 1.0, "ms": 1e3, "s": 1e6}


def _importable_build() -> list[Path]:
    """The build tree of the snowbuild package on sys.path (<build>/python/snowbuild), if there is one:
    the binary of the same build as the engine being benchmarked. Found without importing it."""
    spec = importlib.util.find_spec("snowbuild")
    if spec is None or not spec.origin:
        return []
    return [Path(spec.origin).resolve().parents[2]]


def default_binary() -> str:
    """Where the build puts the binary: $SNOWBUILD_BUILD_DIR, the build of the importable snowbuild, or
    <repo>/build (the repository holding this bench/ directory)."""
    repo = Path(__file__).resolve().parents[1]
    candidates = []
    if os.environ.get("SNOWBUILD_BUILD_DIR"):
        candidates.append(Path(os.environ["SNOWBUILD_BUILD_DIR"]))
    candidates += _importable_build() + [repo / "build"]
    paths = [c / "native" / "bench" / BINARY_NAME for c in candidates]
    return str(next((p for p in paths if p.is_file()), paths[-1]))


def _check_binary(binary: str) -> None:
    if not os.path.isfile(binary) or not os.access(binary, os.X_OK):
        raise RuntimeError(
            f"micro-benchmark binary {binary!r} not found or not executable; build with scripts/setup.sh "
            f"(it builds {BINARY_NAME} into <build>/native/bench; an old build directory may need "
            f"'cmake -S . -B build -DSNOWBUILD_BENCHMARKS=ON' first)")


def _record(entry: dict, repetitions: int) -> dict:
    scale = _TO_MICROSECONDS[entry.get("time_unit", "ns")]
    return {
        "name": entry.get("run_name", entry["name"]),
        "real_time_us": entry["real_time"] * scale,
        "cpu_time_us": entry["cpu_time"] * scale,
        "iterations": None if entry.get("run_type") == "aggregate" else entry.get("iterations"),
        "repetitions": repetitions,
        "counters": {k: v for k, v in entry.items() if k not in _STANDARD_KEYS and isinstance(v, (int, float))},
        "error": entry.get("error_message") if entry.get("error_occurred") else None,
    }


def parse(path: str) -> list[dict]:
    """Records from a Google Benchmark JSON file: the median aggregate of each benchmark where there is
    one, else its single run (or its error), in the order the binary ran them."""
    with open(path, encoding="utf-8") as f:
        entries = json.load(f)["benchmarks"]
    order: list[str] = []
    median: dict[str, dict] = {}
    runs: dict[str, list[dict]] = {}
    for e in entries:
        key = e.get("run_name", e["name"])
        if key not in order:
            order.append(key)
        if e.get("run_type") == "aggregate":
            if e.get("aggregate_name") == "median":
                median[key] = e
        else:
            runs.setdefault(key, []).append(e)
    records = []
    for key in order:
        errors = [e for e in runs.get(key, []) if e.get("error_occurred")]
        if errors:
            records.append(_record(errors[0], len(runs[key])))
        elif key in median:
            records.append(_record(median[key], median[key].get("repetitions", 1)))
        elif runs.get(key):
            records.append(_record(runs[key][0], len(runs[key])))
    return records


def run(binary: str, out_dir: str, repetitions: int = 3, benchmark_filter: str | None = None,
        min_time: float | None = None) -> list[dict]:
    """Run every micro-benchmark @repetitions times (median kept), write <out_dir>/micro.json, and return
    one dict per benchmark: name, real_time_us and cpu_time_us per iteration, counters, error (or None).
    Raises RuntimeError when the binary is missing or fails."""
    _check_binary(binary)
    os.makedirs(out_dir, exist_ok=True)
    out = os.path.join(out_dir, "micro.json")
    cmd = [binary, "--benchmark_format=json", f"--benchmark_out={out}", "--benchmark_out_format=json"]
    if repetitions > 1:
        cmd += [f"--benchmark_repetitions={repetitions}", "--benchmark_report_aggregates_only=true"]
    if benchmark_filter:
        cmd.append(f"--benchmark_filter={benchmark_filter}")
    if min_time is not None:
        cmd.append(f"--benchmark_min_time={min_time}")
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0 or not os.path.isfile(out):
        raise RuntimeError(f"{binary} failed (exit {proc.returncode}): {proc.stderr.strip()[-2000:]}")
    return parse(out)


def _si(value: float) -> str:
    """3 significant digits with an SI prefix (n, µ, k, M, G); plain between 10^-3 and 10^4."""
    a = abs(value)
    if a == 0 or 1e-3 <= a < 1e4:
        return f"{value:.4g}"
    for factor, prefix in ((1e9, "G"), (1e6, "M"), (1e3, "k"), (1e-6, "µ"), (1e-9, "n")):
        if a >= factor:
            return f"{value / factor:.3g}{prefix}"
    return f"{value:.3g}"


def _time(us: float) -> str:
    """A time in µs: 4 significant digits, whole numbers with thousands separators from 1000 up."""
    return f"{us:,.0f}" if us >= 1000 else f"{us:.4g}"


def table(records: list[dict]) -> str:
    """A Markdown table of @records: benchmark, real and CPU time per iteration (µs), counters."""
    lines = ["| benchmark | real µs/iter | CPU µs/iter | counters |", "|---|---:|---:|---|"]
    for r in records:
        if r.get("error"):
            counters = f"**error:** {r['error']}"
        else:
            counters = ", ".join(f"{k} {_si(v)}" for k, v in sorted(r["counters"].items()))
        lines.append(f"| {r['name']} | {_time(r['real_time_us'])} | {_time(r['cpu_time_us'])} | {counters} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Command line: run the benchmarks, write micro.json and micro.md to --out, print the table."""
    ap = argparse.ArgumentParser(prog="bench/microbench.py", description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="directory for micro.json and micro.md")
    ap.add_argument("--binary", default=None, help=f"path of {BINARY_NAME} (default: the build tree's)")
    ap.add_argument("--repetitions", type=int, default=3, help="runs per benchmark; the median is kept")
    ap.add_argument("--filter", default=None, help="regular expression of benchmark names to run")
    args = ap.parse_args(argv)
    try:
        records = run(args.binary or default_binary(), args.out, args.repetitions, args.filter)
    except RuntimeError as e:
        print(f"microbench: {e}", file=sys.stderr)
        return 1
    text = table(records)
    with open(os.path.join(args.out, "micro.md"), "w", encoding="utf-8") as f:
        f.write(text)
    print(text, end="")
    return 0 if not any(r["error"] for r in records) else 1


if __name__ == "__main__":
    sys.exit(main())
