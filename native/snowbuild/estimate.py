"""How big a bake will be, before it starts: voxels, memory, snow packages a frame, and the time of the scan
conversion and of one frame, from a quick probe of the same scene at a coarser voxel size.

No bpy, no printing. The add-on asks before starting a bake this finds large; both command lines print it.

**The probe keeps everything a voxel sees.** The scene is scan-converted at ``s`` times the voxel size,
with packages ``s`` times the radius, so the narrow band is as many voxels wide, a deposit raises as many
voxels and a re-initialization covers as many as in the bake. What changes is known: the band of a
surface holds 1/s² as many voxels, a package falls and slides in 1/s as many steps (each step is a few
voxels long), and a frame emits 1/s³ as many packages (the probe's snowfall is set so that one batch,
PROBE_PACKAGES, falls). A probe frame then gives the time per package of tracing, of deposits and of
re-initialization:

    voxels = V_probe * s²
    scan   = on the line through (V_probe, t_probe) and a scan COARSE_PROBE times coarser (the fixed part)
    frame  = N * (s * trace + deposit + reinit) / N_probe + (the rest of the probe frame) * voxels / V_probe
             + the wind solve (its grid does not depend on the voxel size)
    memory = FRAME_GRIDS level sets, their size on the same kind of line, and the coarse collision field
             (snowbuild.estimate_collision_bytes) where packages reach past the band

with ``s`` chosen so that the probe holds about PROBE_VOXELS voxels (s = 1, the bake's own scan, for a
small scene). Measured against real runs (README, "Before a bake"): voxels within 5%, times within a
factor of 2 on a loaded machine — enough to tell a bake of seconds from one of an hour, which is what it
is for.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Mapping, Optional, Sequence

from . import _core
from .scene import buildup_settings, validate_settings

__all__ = ["BakeEstimate", "DEFAULT_BUDGET", "estimate_bake", "probe_scale"]

PROBE_VOXELS = 250_000  # voxels of the probe's level set: about 0.1 s of scan conversion here
COARSE_PROBE = 8.0  # the second probe's voxel size, in probe voxels: 1/64 of its voxels
PROBE_PACKAGES = 128  # packages of the probe frame: one batch of the default size
# Grids alive at once during a frame: phi_S, phi_D, the frame's working copy of phi_D (or, when it runs on
# phi_D itself, the backup of the leaves it writes: no more than phi_D), and the snow layer (phi_D - phi_S)
# made to write the frame; the re-initialization masks are small beside them.
FRAME_GRIDS = 4
DEFAULT_BUDGET = 8 << 30  # the scan conversion's default memory budget (snowbuild.scan_convert)
COLLISION_BUDGET = 8 << 30  # the engine's for the coarse collision field (Simulation::kCollisionBudgetBytes)
MAX_PROBE_VOXEL = 10.0  # the settings' largest voxel size and radius the probe may use
MAX_PROBE_RADIUS = 100.0
MAX_PACKAGES_PER_FRAME = 10_000_000  # the engine's limit (Buildup.cc, kMaxPackagesPerFrame)
MIN_VOXELS_ACROSS = 4  # the probe's voxel is at most 1/4 of each object's second-largest extent


@dataclass(frozen=True)
class BakeEstimate:
    """What a bake of these meshes with these settings will cost (``None``: not estimated, see ``note``)."""

    voxels: int  #: active voxels of the scene's level set at the bake's voxel size
    memory_bytes: int  #: peak memory of a frame: FRAME_GRIDS grids of the scene's level set
    scan_bytes: int  #: the engine's own estimate of the scan conversion, which the memory budget refuses on
    budget_bytes: int  #: that budget
    packages: Optional[int]  #: packages emitted a frame (the first; later ones are about the same)
    scan_seconds: Optional[float]
    frame_seconds: Optional[float]  #: run time of one frame (as the progress lines report it)
    frames: int  #: frames the bake asks for
    voxel_size: float
    probe_voxel_size: Optional[float]  #: the probe's voxel size (= voxel_size: the bake's own scan)
    probe_seconds: float  #: what the probe itself took
    note: str = ""  #: why a figure is missing, or that the scan conversion will refuse
    #: the probe's scan conversion when it was the bake's own (probe_voxel_size == voxel_size), for the bake
    #: of these meshes to start from instead of converting them again; None otherwise
    solid: Any = field(default=None, repr=False, compare=False)

    @property
    def over_budget(self) -> bool:
        return self.scan_bytes > self.budget_bytes

    @property
    def total_seconds(self) -> Optional[float]:
        if self.scan_seconds is None or self.frame_seconds is None:
            return None
        return self.scan_seconds + self.frames * self.frame_seconds

    def large_reasons(self, max_seconds: float, max_bytes: float) -> list[str]:
        """Why this bake is large against the limits (empty: it is not): each figure over its limit."""
        reasons = []
        if self.scan_seconds is not None and self.scan_seconds > max_seconds:
            reasons.append(f"scan conversion about {duration(self.scan_seconds)}")
        if self.frame_seconds is not None and self.frame_seconds > max_seconds:
            reasons.append(f"about {duration(self.frame_seconds)} a frame")
        if self.memory_bytes > max_bytes:
            reasons.append(f"about {size(self.memory_bytes)} of memory")
        return reasons

    def lines(self) -> list[str]:
        """The estimate for people, one figure a line (the add-on's dialog draws these)."""
        out = [f"Voxels: {count(self.voxels)} at {length(self.voxel_size)}",
               f"Memory: about {size(self.memory_bytes)}"]
        if self.packages is not None:
            out.append(f"Snow packages: {count(self.packages)} a frame")
        if self.scan_seconds is not None:
            out.append(f"Scan conversion: about {duration(self.scan_seconds)}")
        if self.frame_seconds is not None:
            total = self.total_seconds
            out.append(f"Each frame: about {duration(self.frame_seconds)}"
                       + (f" ({self.frames} frames: about {duration(total)} in all)" if total is not None else ""))
        if self.probe_voxel_size is not None:
            what = "the scan conversion itself" if self.probe_voxel_size <= self.voxel_size else \
                f"a probe at {length(self.probe_voxel_size)} voxels"
            out.append(f"Timed on {what} ({self.probe_seconds:.1f} s)")
        if self.note:
            out.append(self.note)
        return out

    def short(self) -> str:
        """A few words for a panel: '37.0 million voxels · 1.2 GiB · about 60 s a frame'."""
        parts = [f"{count(self.voxels)} voxels", size(self.memory_bytes)]
        if self.frame_seconds is not None:
            parts.append(f"about {duration(self.frame_seconds)} a frame")
        return " · ".join(parts)

    def summary(self) -> str:
        """The estimate on one line (the command lines print this before the scan conversion)."""
        parts = [f"{count(self.voxels)} voxels", f"about {size(self.memory_bytes)}"]
        if self.packages is not None:
            parts.append(f"{count(self.packages)} packages a frame")
        if self.scan_seconds is not None:
            parts.append(f"scan conversion about {duration(self.scan_seconds)}")
        if self.frame_seconds is not None:
            parts.append(f"about {duration(self.frame_seconds)} a frame")
        text = "estimate: " + ", ".join(parts)
        if self.probe_voxel_size is not None and self.probe_voxel_size > self.voxel_size:
            text += f" (probe at {length(self.probe_voxel_size)} voxels, {self.probe_seconds:.1f} s)"
        return text + (f"; {self.note}" if self.note else "")


# ---- numbers for people -----------------------------------------------------------------------------

def count(n: float) -> str:
    """12,345 / 4.2 million / 1.3 billion."""
    if n >= 1e9:
        return f"{n / 1e9:.1f} billion"
    if n >= 1e6:
        return f"{n / 1e6:.1f} million"
    return f"{int(round(n)):,}"


def size(n: float) -> str:
    return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{max(n, 0) / 2**20:.0f} MiB"


def duration(seconds: float) -> str:
    if seconds < 10:
        return f"{seconds:.1f} s"
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def length(metres: float) -> str:
    return f"{metres * 100:.3g} cm" if metres < 1 else f"{metres:.3g} m"


# ---- the probe ----------------------------------------------------------------------------------------

def _bounds(meshes: Sequence[Any]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    boxes = [m.bounds() for m in meshes]
    lo = tuple(min(b[0][i] for b in boxes) for i in range(3))
    hi = tuple(max(b[1][i] for b in boxes) for i in range(3))
    return lo, hi


def _guessed_voxels(scan_bytes: float, half_width: float) -> float:
    """Band voxels behind the engine's byte estimate, which counts 2 * half_width + 8 voxels of band across
    every face at 24 bytes each (ScanConvert.cc): a first guess, to size the probe."""
    return scan_bytes / 24.0 * (2.0 * half_width) / (2.0 * half_width + 8.0)


def probe_scale(meshes: Sequence[Any], settings: Mapping[str, Any], half_width: float,
                probe_voxels: int = PROBE_VOXELS) -> float:
    """The factor s >= 1 of the probe's voxel size: about ``probe_voxels`` voxels in the probe, but never so
    coarse that an object is under MIN_VOXELS_ACROSS voxels across."""
    dx, r = float(settings["voxel_size"]), float(settings["radius"])
    scan_bytes = _core.estimate_scan_bytes(list(meshes), dx, half_width)
    wanted = math.sqrt(max(_guessed_voxels(scan_bytes, half_width) / probe_voxels, 1.0))
    cap = min(MAX_PROBE_VOXEL / dx, MAX_PROBE_RADIUS / r)
    for m in meshes:
        lo, hi = m.bounds()
        extents = sorted((hi[i] - lo[i] for i in range(3)), reverse=True)
        cap = min(cap, extents[1] / (MIN_VOXELS_ACROSS * dx))
    # A power of two: r * s / (dx * s) is then exactly r / dx, so the probe's band is as many voxels wide.
    s = 2.0 ** max(0, round(math.log2(wanted)))
    while s > 1.0 and s > cap:
        s /= 2.0
    return s


def _probe_settings(settings: Mapping[str, Any], s: float, patch_area: float) -> dict[str, Any]:
    """The bake's settings with every length scaled by s, and a snowfall that emits about PROBE_PACKAGES,
    but never a deeper layer in voxels than the bake's (s times its snowfall): packages piling up on one
    another cost more than packages landing on the ground."""
    probe = dict(settings)
    probe["voxel_size"] = settings["voxel_size"] * s
    probe["radius"] = settings["radius"] * s
    probe["min_package_volume"] = settings.get("min_package_volume", 0.0) * s ** 3
    probe["max_steps"] = max(10, int(math.ceil(settings.get("max_steps", 5000) / s)))
    if settings.get("snowfall", 0.0) > 0.0 and patch_area > 0.0:
        package = 4.0 / 3.0 * math.pi * probe["radius"] ** 3
        probe["snowfall"] = min(100.0, s * settings["snowfall"], PROBE_PACKAGES * package / patch_area)
    return probe


def estimate_bake(meshes: Sequence[Any], settings: Mapping[str, Any], *, interrupter: Optional[Any] = None,
                  memory_budget: float = DEFAULT_BUDGET, probe_voxels: int = PROBE_VOXELS) -> BakeEstimate:
    """Estimate a bake of ``meshes`` (snowbuild.Mesh, world space) with ``settings`` (a scene settings dict).

    Runs the probe (two scan conversions and one or two frames, about 0.3 s) unless the scan conversion
    would be refused for memory; ``interrupter`` cancels it (snowbuild.Cancelled).
    Raises ValueError for bad settings or meshes, as the bake would.
    """
    from .bake import band_half_width  # bake imports this module

    meshes = list(meshes)
    settings = validate_settings(settings, "settings")
    if not meshes:
        raise ValueError("no meshes to estimate; select at least one mesh object")
    dx, radius = float(settings["voxel_size"]), float(settings["radius"])
    half_width = band_half_width(radius, dx)
    scan_bytes = int(_core.estimate_scan_bytes(meshes, dx, half_width))
    guessed = int(_guessed_voxels(scan_bytes, half_width))
    common = dict(scan_bytes=scan_bytes, budget_bytes=int(memory_budget), frames=int(settings.get("frames", 0)),
                  voxel_size=dx)
    if scan_bytes > memory_budget:
        return BakeEstimate(voxels=guessed, memory_bytes=scan_bytes, packages=None, scan_seconds=None,
                            frame_seconds=None, probe_voxel_size=None, probe_seconds=0.0,
                            note=f"over the memory budget of {size(memory_budget)}: the scan conversion will "
                                 f"refuse it; use a larger voxel size", **common)
    # Packages wider than the band reads: the engine's coarse collision field, refused above its budget.
    collision = int(_core.estimate_collision_bytes(meshes, dx, radius))
    if collision > COLLISION_BUDGET:
        return BakeEstimate(voxels=guessed, memory_bytes=collision, packages=None, scan_seconds=None,
                            frame_seconds=None, probe_voxel_size=None, probe_seconds=0.0,
                            note=f"over the memory budget of {size(COLLISION_BUDGET)}: the collision field for "
                                 f"packages of radius {radius:g} m will be refused; use a smaller package radius",
                            **common)
    started = time.perf_counter()
    lo, hi = _bounds(meshes)
    patch_area = (hi[0] - lo[0]) * (hi[1] - lo[1])
    s = probe_scale(meshes, settings, half_width, probe_voxels)
    _warm_up(half_width, interrupter)
    solid, scan_s, s = _probe_scan(meshes, dx, half_width, s, interrupter)
    probe_settings = _probe_settings(settings, s, patch_area)
    frame = _probe_frame(solid, probe_settings, interrupter, runs=2 if s > 1.0 else 1, meshes=meshes)

    probe_voxels_found = solid.active_voxel_count
    voxels = probe_voxels_found * s * s
    voxel_ratio = voxels / probe_voxels_found  # the bake's voxels per probe voxel
    if s > 1.0:
        coarse = _second_probe(meshes, dx, half_width, s, interrupter)
        scan_seconds = _along_line((probe_voxels_found, scan_s), coarse and coarse[:2], voxels)
        grid_bytes = _along_line((probe_voxels_found, solid.memory_bytes), coarse and (coarse[0], coarse[2]), voxels)
    else:  # the bake's own scan conversion
        scan_seconds, grid_bytes = scan_s, solid.memory_bytes
    packages, frame_s = _frame_estimate(frame, settings, probe_settings, s, voxel_ratio)
    memory = int(FRAME_GRIDS * grid_bytes) + collision
    note = ""
    if packages is not None and packages > MAX_PACKAGES_PER_FRAME:
        note = (f"more than the {count(MAX_PACKAGES_PER_FRAME)} packages a frame may hold: the first frame will "
                f"refuse it; use a larger package radius or less snowfall")
    return BakeEstimate(voxels=int(voxels), memory_bytes=memory, packages=packages, scan_seconds=scan_seconds,
                        frame_seconds=frame_s, probe_voxel_size=dx * s, probe_seconds=time.perf_counter() - started,
                        note=note, solid=solid if s <= 1.0 else None, **common)


def _frame_estimate(frame: Mapping[str, Any], settings: Mapping[str, Any], probe_settings: Mapping[str, Any],
                    s: float, voxel_ratio: float) -> tuple[Optional[int], float]:
    """(packages a frame, seconds a frame) of the bake from the probe frame's statistics: the per-package
    work scaled to the bake's packages (tracing takes s times the steps), the rest (copying and measuring
    phi_D) by the voxel ratio, the wind solve as it is."""
    wind = frame.get("time_wind", 0.0)
    per_package = frame["time_trace"] + frame["time_deposit"] + frame["time_reinit"]
    rest = max(0.0, frame["time_total"] - per_package - wind) * voxel_ratio
    if frame["emitted"] > 0:
        packages = int(round(frame["emitted"] * settings["snowfall"] / probe_settings["snowfall"] * s ** 3))
        work = (s * frame["time_trace"] + frame["time_deposit"] + frame["time_reinit"]) / frame["emitted"]
        return packages, packages * work + rest + wind
    if settings.get("snowfall", 0.0) <= 0.0:
        return 0, rest + wind
    return None, frame["time_total"]  # no package fell on the probe: nothing to scale from


def _warm_up(half_width: float, interrupter: Optional[Any]) -> None:
    """A first engine call pays for starting threads (tens of milliseconds): not the probe's to time."""
    box = _core.Mesh("warm-up", [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1],
                                 [0, 1, 1]],
                     None, [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [2, 3, 7, 6], [0, 4, 7, 3], [1, 2, 6, 5]])
    _core.scan_convert([box], 0.1, half_width, interrupter=interrupter)


def _probe_scan(meshes: Sequence[Any], dx: float, half_width: float, s: float,
                interrupter: Optional[Any]) -> tuple[Any, float, float]:
    """(solid, seconds, s) of the probe's scan conversion; a probe so coarse that an object vanishes
    (an empty level set) is tried again finer, down to the bake's own voxel size."""
    while True:
        try:
            t0 = time.perf_counter()
            solid = _core.scan_convert(meshes, dx * s, half_width, interrupter=interrupter)
            return solid, time.perf_counter() - t0, s
        except ValueError:
            if s <= 1.0:
                raise
            s = max(1.0, s / 2.0)


def _second_probe(meshes: Sequence[Any], dx: float, half_width: float, s: float,
                  interrupter: Optional[Any]) -> Optional[tuple[int, float, int]]:
    """(voxels, seconds, bytes) of a scan conversion at COARSE_PROBE times the probe's voxel size, which
    costs about the fixed part alone; None when an object vanishes at that size."""
    try:
        t0 = time.perf_counter()
        coarse = _core.scan_convert(meshes, dx * s * COARSE_PROBE, half_width, interrupter=interrupter)
        return coarse.active_voxel_count, time.perf_counter() - t0, coarse.memory_bytes
    except ValueError:
        return None


def _along_line(fine: tuple[float, float], coarse: Optional[tuple[float, float]], voxels: float) -> float:
    """y at ``voxels`` on the line through the probes' (voxels, y), for y a time or a size: part of a small
    grid's cost is fixed (about 15 ms an object to scan-convert, measured; the tree's upper nodes, ~0.3
    MiB, are most of a small grid), which a straight proportion to the probe would multiply too (the
    issue's scene: 2.6x the scan time, 2.7x the memory). Never steeper than that proportion; proportional
    when there is no second probe or no line to draw (timing noise on a busy machine)."""
    proportional = fine[1] / fine[0]
    per_voxel = proportional
    if coarse is not None and fine[0] > coarse[0]:
        slope = (fine[1] - coarse[1]) / (fine[0] - coarse[0])
        per_voxel = min(slope, proportional) if slope > 0.0 else proportional
    return fine[1] + per_voxel * (voxels - fine[0])


def _probe_frame(solid: Any, settings: Mapping[str, Any], interrupter: Optional[Any], runs: int,
                 meshes: Sequence[Any] = ()) -> Mapping[str, Any]:
    """The statistics of the quickest of ``runs`` probe frames (each snows on the one before): on a shared
    machine one short run can take twice as long as the next. (A probe at the bake's own voxel size runs
    one: it is as long as the bake's frame.) Snow sheds off the faces of ``meshes`` that hold none, as in
    the bake: a block canopy's packages slide on to its edges instead of resting where they land."""
    no_stick = _core.no_stick_mask(list(meshes), solid.voxel_size, interrupter=interrupter) if meshes else None
    sim = _core.Simulation(solid, buildup_settings(settings), no_stick=no_stick)
    frames = [sim.run_frame(interrupter) for _ in range(runs)]
    return min(frames, key=lambda f: f["time_total"] / max(f["emitted"], 1))
