"""The frame driver: scan-convert a scene, run the buildup frame by frame, keep every frame on disk.

Shared by the command line (``python3 -m snowbuild run``) and the Blender add-on, so it never imports bpy
and never prints: it reports through a ``progress`` callback that receives :class:`Progress` values (from
the thread that calls :meth:`Bake.run`).

The cache directory holds, for every frame N (frame 0 is the scene before any snow, frame N is N frames
of snowfall):

* ``snow_NNNN.vdb``: the grids ``surface`` (phi_D), ``solid`` (phi_S) and ``snow`` (the snow layer), with
  file metadata ``frame``, ``emission_carry``, ``scene_digest``, ``half_width``, every setting but
  ``frames`` as ``setting_<name>``, every statistic of the frame as ``stat_<name>`` and the timings as
  ``time_<name>`` (scalars only).
* ``snow_NNNN.json``: ``{"format": "snowbuild-frame", "version": 2, "frame", "settings", "statistics",
  "timings", "emission_carry", "scene_digest", "half_width", "files", "snowbuild_version"}``; ``files``
  binds the frame's VDBs (``{"vdb": {"size", "sha256"}, "wind.vdb": ...}``), so a VDB swapped or damaged
  under a frame's name is refused, naming it, and never deleted by :func:`free`.
* ``snow_cache.lock``, while a bake or a free writes the directory: held (flock) by it alone, so a second
  one is refused with :class:`CacheBusy` naming the holder's PID. The kernel drops it when its holder
  dies, and the next bake takes it over.

Both frame files are written whole or not at all (an O_EXCL | O_NOFOLLOW temporary, fsync'ed, read back,
renamed into place), the VDB first: a frame whose JSON exists is complete. A full disk or a file-size
limit is an OSError naming the file, and nothing is renamed into place. A bake into a directory that
already holds frames 0..k of the same scene and settings continues at k + 1 from frame k's grids; one
with different settings or geometry is refused (bake into a new directory or :func:`free` the cache
first). Frames between the cache's last one and the first frame
asked for are baked and written too: frame N needs frames 1..N-1 first, and the cache stays contiguous.

Cancel with the :class:`snowbuild.Interrupter` passed in; the frame being run is dropped, every completed
frame stays on disk, and :meth:`Bake.run` returns a result with ``canceled`` set.
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, NamedTuple, Optional, Sequence

from . import _core
from . import cache_files
from .background import InThread, run_beside
from .cache_files import CacheBusy
from .estimate import BakeEstimate, estimate_bake
from .scene import MAX_FRAMES, Scene, buildup_settings, geometry_differences, validate_settings

__all__ = [
    "Bake",
    "BakeResult",
    "CacheBusy",
    "CacheMismatch",
    "CacheState",
    "Progress",
    "band_half_width",
    "cached_frames",
    "frame_path",
    "free",
    "inspect",
    "parse_frames",
]

SCAN_POLL = 0.02  # seconds between two looks at the interrupter while the scan conversion runs
# A frame's files are written while the next frame runs up to this many active voxels in its grids (one
# grid read back at a time, about 50 MB at most; the 512^3 bunny's solid alone holds 16 million): see
# Bake._run_locked.
OVERLAP_MAX_VOXELS = 12_000_000
FORMAT = "snowbuild-frame"
FORMAT_VERSION = 2  # 2: "files" binds each frame's VDBs (size, sha256)
_OWN_FILE = re.compile(r"^snow_(\d{4,})\.(vdb|json|wind\.vdb)(\.tmp\d+)?$")
# A frame's JSON is 1-3 kB; a file far larger under its name is not one and is never parsed.
MAX_FRAME_JSON_BYTES = 1 << 20
# Settings that say which frames to bake, not what a frame holds: not compared on resume.
_NOT_COMPARED = ("frames",)


class CacheMismatch(ValueError):
    """The directory holds frames of a different scene or different settings."""


@dataclass(frozen=True)
class Progress:
    """One report from a bake.

    kind: "estimate" (what the bake will cost, before the scan conversion; see snowbuild.estimate),
    "scan" (scan conversion starts; frame 0), "resume" (continuing from cached frame `frame`),
    "frame" (frame `frame` is on disk; `stats` and `seconds` are its statistics and run time),
    "up_to_date" (nothing to do), "canceled" (frame `frame` was canceled) or "done".
    """

    kind: str
    frame: int
    last: int
    seconds: float = 0.0
    stats: Mapping[str, Any] = field(default_factory=dict)
    message: str = ""

    def line(self) -> Optional[str]:
        """One line for a console or log about this report (the command line and Blender print the same),
        or None for a report not worth a line."""
        if self.kind in ("estimate", "scan", "resume", "up_to_date", "done"):
            return self.message
        if self.kind != "frame":
            return None
        parts = [f"frame {self.frame}/{self.last}", f"{self.seconds:.2f} s"]
        if self.frame == 0:
            parts.append(f"scene scan-converted, {self.stats.get('active_voxels', 0)} voxels")
        for label, key, fmt, unit in _PROGRESS_COLUMNS:
            if key in self.stats:
                value = self.stats[key]
                parts.append(f"{label} {fmt.format(value) if isinstance(value, (int, float)) else value}{unit}")
        return "  ".join(parts)


# A frame's statistics in its progress line: (label, key, format, unit).
_PROGRESS_COLUMNS = (
    ("emitted", "emitted", "{:d}", ""),
    ("deposited", "deposits", "{:d}", ""),
    ("lost", "lost", "{:d}", ""),
    ("added", "volume_added", "{:.4g}", " m3"),
)


def parse_frames(text: str, option: str = "--frames") -> tuple[int, int]:
    """A frame range as both command lines take it: 'N' is 1..N ('0' is frame 0 alone), 'FIRST-LAST' is
    FIRST..LAST. ValueError naming ``option`` for anything else, or a range past the scene format's cap."""
    t = str(text).strip()
    try:
        if "-" in t:
            a, b = t.split("-", 1)
            first, last = int(a), int(b)
        else:
            last = int(t)
            first = 1 if last >= 1 else 0
    except ValueError:
        raise ValueError(f"{option} must be N (frames 1..N) or FIRST-LAST, e.g. 24 or 1-24; got {text!r}") from None
    if first < 0 or last < first:
        raise ValueError(f"{option} {t}: need 0 <= FIRST <= LAST")
    if last > MAX_FRAMES:
        raise ValueError(f"{option} {t}: the last frame may be at most {MAX_FRAMES}; bake fewer frames")
    return first, last


def _active_voxels(snap: "_Snapshot") -> int:
    return sum(g.active_voxel_count for g in (snap.surface, snap.solid, snap.snow, *snap.wind))


class _Snapshot(NamedTuple):
    """A frame's grids and figures, as the simulation left them, to be written (held, they stay so)."""
    frame: int
    surface: Any
    solid: Any
    snow: Any
    wind: list
    carry: float
    stats: dict
    timings: dict


@dataclass
class BakeResult:
    first: int
    last: int
    written: list[int]
    resumed_from: Optional[int]
    canceled: bool = False
    canceled_at: Optional[int] = None
    message: str = ""


def frame_path(directory: str | os.PathLike, frame: int, ext: str = "vdb") -> str:
    return os.path.join(os.fspath(directory), f"snow_{frame:04d}.{ext}")


def band_half_width(radius: float, voxel_size: float) -> float:
    """Narrow-band half width in voxels: ceil(r / dx) + 2, clamped to [3, 8] (beyond, the engine's coarse
    collision field answers the contact test |phi| <= r)."""
    return float(_core.required_half_width(radius, voxel_size))


def _scalar(v: Any) -> bool:
    return isinstance(v, (bool, int, float, str))


def _json_safe(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, Mapping):
        return {str(k): _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    return str(v)


def _write_json_atomic(path: str, data: Mapping[str, Any]) -> None:
    cache_files.write_json_atomic(path, _json_safe(data))


def _read_frame_json(path: str) -> Optional[dict[str, Any]]:
    """The frame JSON at ``path``, or None when it is not one (read in bounded memory: see
    cache_files.read_small_file)."""
    raw = cache_files.read_small_file(path, MAX_FRAME_JSON_BYTES)
    if raw is None:
        return None
    try:
        data = json.loads(raw.decode("utf-8"))
    except ValueError:  # UnicodeDecodeError and JSONDecodeError both
        return None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        return None
    return data


def _why_unreadable(path: str, error: BaseException) -> str:
    """The engine's reason a file does not read, said of "it" (the caller's message names the file)."""
    why = " ".join(str(error).replace(f"'{path}'", "it").split())
    return why[:-len("; move it away")] if why.endswith("; move it away") else why


def _compared(settings: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in settings.items() if k not in _NOT_COMPARED}


def _cached(directory: str) -> tuple[int, dict[int, dict[str, Any]]]:
    """(k, {frame: json}) where frames 0..k are complete (json and vdb present); k = -1 for none."""
    frames: dict[int, dict[str, Any]] = {}
    try:
        names = os.listdir(directory)
    except (FileNotFoundError, NotADirectoryError):  # holds no frames; writing there says why it cannot
        return -1, frames
    for name in names:
        m = _OWN_FILE.match(name)
        if not m or m.group(2) != "json" or m.group(3):
            continue
        n = int(m.group(1))
        data = _read_frame_json(os.path.join(directory, name))
        if data is not None and data.get("frame") == n:
            frames[n] = data
    k = -1
    while (k + 1) in frames and _vdb_present(directory, k + 1):
        k += 1
    return k, frames


def _vdb_present(directory: str, n: int) -> bool:
    path = frame_path(directory, n, "vdb")
    return os.path.isfile(path) and not os.path.islink(path)


def _verify_frame_files(directory: str, n: int, data: Mapping[str, Any], digest: bool) -> None:
    """Refuse, naming the file, a VDB of frame n that is not the one the bake wrote (swapped, damaged):
    its size, and with ``digest`` its sha256, against the binding in the frame's JSON. Never deleted or
    overwritten: it may be someone's file."""
    files = data.get("files")
    if not isinstance(files, Mapping):  # a version-1 frame binds nothing
        return
    for kind, expected in sorted(files.items()):
        if not isinstance(expected, Mapping):
            continue
        path = frame_path(directory, n, kind)
        why = cache_files.binding_differs(path, expected, digest=digest)
        if why:
            raise CacheMismatch(f"{path} is not the file this bake wrote for frame {n} ({why}): it was "
                                f"replaced or damaged. Move it away to re-bake from frame {max(n - 1, 0)}, "
                                f"or bake into a new directory")


def cached_frames(directory: str | os.PathLike) -> int:
    """The last frame k such that frames 0..k are complete in the directory; -1 when there are none."""
    return _cached(os.fspath(directory))[0]


def _written_by_a_bake(path: str, frame: int) -> bool:
    """Whether the VDB at `path`, which no frame JSON binds (a bake killed between its renames), says
    in its own file metadata (read alone, bounded) that a bake wrote it for `frame`."""
    if os.path.islink(path) or not os.path.isfile(path):
        return os.path.islink(path)  # a link is only ever removed, never followed
    try:
        return _core.read_vdb_metadata(path).get("frame") == frame
    except (OSError, RuntimeError, ValueError):
        return False


def free(directory: str | os.PathLike) -> list[str]:
    """Delete the files a bake wrote in `directory` (snow_NNNN.vdb/.json and their temporaries), nothing else.

    Returns the paths removed. The directory itself and any other file in it are left alone, and so is a
    VDB that its frame's JSON says is not the one the bake wrote (another size: a file put there by
    someone else), or that no JSON binds and whose own metadata does not name its frame. Raises CacheBusy
    while a bake writes the directory.
    """
    directory = os.fspath(directory)
    removed: list[str] = []
    if not os.path.isdir(directory):
        return removed
    with cache_files.CacheLock(directory):
        names = sorted(os.listdir(directory))
        _, frames = _cached(directory)
        for name in names:
            m = _OWN_FILE.match(name)
            if not m:
                continue
            path = os.path.join(directory, name)
            binding = (frames.get(int(m.group(1)), {}).get("files") or {}).get(m.group(2))
            if not m.group(3) and isinstance(binding, Mapping) and \
                    cache_files.binding_differs(path, binding, digest=False) not in ("", "missing"):
                continue
            if not m.group(3) and not isinstance(binding, Mapping) and m.group(2) != "json" and \
                    not _written_by_a_bake(path, int(m.group(1))):
                continue  # no JSON binds it and its own metadata does not name its frame: another's file
            if os.path.isfile(path) or os.path.islink(path):
                os.remove(path)
                removed.append(path)
    return removed


def _differences(cached: Mapping[str, Any], now: Mapping[str, Any]) -> str:
    parts = []
    for key in sorted(set(cached) | set(now)):
        a, b = cached.get(key, "(unset)"), now.get(key, "(unset)")
        if a != b:
            parts.append(f"{key}: {a!r} in the cache, {b!r} now")
    return "; ".join(parts)


def _mismatch(directory: str, frames: Mapping[int, Mapping[str, Any]], settings: Mapping[str, Any],
              digest: Optional[str]) -> str:
    """Why frames cached in `directory` cannot be continued by a bake of `settings` (and of the geometry
    `digest`, when given); "" when they can."""
    want = _compared(settings)
    for n in sorted(frames):
        data = frames[n]
        got = _compared(data.get("settings", {}))
        if got != want:
            return f"{directory} holds frame {n} baked with different settings ({_differences(got, want)})"
        if digest is not None and data.get("scene_digest") != digest:
            which = geometry_differences(data.get("scene_digest"), digest)
            return (f"{directory} holds frame {n} of a different scene (the geometry changed"
                    f"{': ' + which if which else ''})")
    return ""


class CacheState(NamedTuple):
    """What a cache directory holds for one bake (see inspect())."""

    last_frame: int  #: frames 0..last_frame are complete; -1 when the directory holds none
    wanted: int  #: the last frame the settings ask for
    mismatch: str  #: "" or why the cached frames are not this bake's (other settings, other geometry)

    @property
    def empty(self) -> bool:
        return self.last_frame < 0

    @property
    def complete(self) -> bool:
        return self.last_frame >= self.wanted and not self.mismatch

    @property
    def resumable(self) -> bool:
        return 0 <= self.last_frame < self.wanted and not self.mismatch


def inspect(directory: str | os.PathLike, settings: Mapping[str, Any], digest: Optional[str] = None) -> CacheState:
    """What `directory` holds and whether a Bake with `settings` (validated, defaults filled in as Bake
    does) can continue it: the one answer the command line, the Python API and the add-on's panel share.
    With `digest` (snowbuild.scene.geometry_digest of the objects) the geometry is compared too, as
    Bake.run() does; without it only the settings are (a caller that has not exported the objects)."""
    directory = os.fspath(directory)
    settings = validate_settings(settings, "settings")
    k, frames = _cached(directory)
    return CacheState(k, int(settings["frames"]), _mismatch(directory, frames, settings, digest))


class Bake:
    """Bake frames of one scene into one directory.

    meshes: world-space snowbuild.Mesh values (not needed when resuming, but always checked for shape).
    settings: a scene settings dict (see snowbuild.scene; validated here, defaults filled in).
    digest: identifies the geometry, stored in each frame and compared on resume; give
        snowbuild.scene.geometry_digest() of the world-space arrays. Without it one is made from the
        meshes' names, counts and areas.
    progress: called with a Progress for each step (from the thread running run()).
    interrupter: a snowbuild.Interrupter; cancel() it from any thread to stop.
    threads: limit the engine's threads (0 = all cores; None = leave as is).
    estimate: a snowbuild.estimate.BakeEstimate made beforehand, or True to make one (a quick probe,
        cancelled by the interrupter too) before a bake that starts with the scan conversion; either is
        reported as an "estimate" Progress before the scan and kept as ``self.estimate``.
    """

    def __init__(self, meshes: Sequence[Any], settings: Mapping[str, Any], directory: str | os.PathLike, *,
                 digest: Optional[str] = None, progress: Optional[Callable[[Progress], None]] = None,
                 interrupter: Optional[Any] = None, threads: Optional[int] = None,
                 estimate: Any = None) -> None:
        self.meshes = list(meshes)
        self.estimate = estimate if isinstance(estimate, BakeEstimate) else None
        self._make_estimate = estimate is True
        self.settings = validate_settings(settings, "settings")
        self.directory = os.fspath(directory)
        self.digest = digest if digest is not None else self._mesh_digest(self.meshes)
        self.progress = progress
        self.interrupter = interrupter
        self.threads = threads
        if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 0):
            raise ValueError(f"threads must be a whole number >= 0 (0 = all cores), got {threads!r}")
        self.half_width = band_half_width(self.settings["radius"], self.settings["voxel_size"]) \
            if "radius" in self.settings else 3.0

    @classmethod
    def from_scene(cls, scene: Scene, directory: str | os.PathLike, **kwargs: Any) -> "Bake":
        return cls(scene.meshes(), scene.settings, directory, digest=scene.digest(), **kwargs)

    @staticmethod
    def _mesh_digest(meshes: Sequence[Any]) -> str:
        import hashlib
        h = hashlib.sha256()
        for m in meshes:
            h.update(f"{m.name}\0{m.vertex_count}\0{m.triangle_count}\0{m.quad_count}\0{m.area:.12e}\0".encode())
            if m.non_sticking_faces:  # only then: a digest of meshes that hold snow everywhere stays as it was
                h.update(f"no-stick {m.non_sticking_faces}\0".encode())
        return "counts:" + h.hexdigest()

    def _emit(self, kind: str, frame: int, last: int, seconds: float = 0.0,
              stats: Optional[Mapping[str, Any]] = None, message: str = "") -> None:
        if self.progress is not None:
            self.progress(Progress(kind, frame, last, seconds, dict(stats or {}), message))

    def cached_frames(self) -> int:
        """Frames 0..k of this bake are on disk (checked against the settings); -1 when none."""
        return self._check_cache()[0]

    def _check_cache(self) -> tuple[int, dict[int, dict[str, Any]]]:
        k, frames = _cached(self.directory)
        mismatch = _mismatch(self.directory, frames, self.settings, self.digest)
        if mismatch:
            raise CacheMismatch(f"{mismatch}; bake into a new directory or free this cache first")
        return k, frames

    def _refuse_foreign_frames(self, k: int, last: int) -> None:
        """Frames k+1..last will be written: a file already under one of their names that this bake cannot
        show it wrote (no JSON binds it) is another's, and is never overwritten. The one exception is a
        killed bake's last frame, k+1, whose .vdb was renamed into place before its JSON: its own metadata
        (read alone, not its grids) names that frame and this scene. A JSON under one of their names is
        written over only when it is a frame JSON of that frame (one whose VDB went missing)."""
        for n in range(k + 1, last + 1):
            json_path = frame_path(self.directory, n, "json")
            if os.path.lexists(json_path) and (_read_frame_json(json_path) or {}).get("frame") != n:
                raise CacheMismatch(f"{json_path} is not a frame JSON this bake wrote, so it is left as it is; "
                                    f"move it away or bake into another directory")
            for ext in ("vdb", "wind.vdb"):
                path = frame_path(self.directory, n, ext)
                if not os.path.lexists(path):
                    continue
                unreadable = ""
                if n == k + 1 and not os.path.islink(path) and os.path.isfile(path):
                    try:  # bounded: a cut or foreign file is refused from its header and grid positions
                        meta = _core.read_vdb_metadata(path)
                    except (OSError, RuntimeError, ValueError) as error:
                        meta, unreadable = {}, _why_unreadable(path, error)
                    ours = meta.get("frame") == n and (ext == "wind.vdb" or meta.get("scene_digest") == self.digest)
                    if ours:
                        continue
                json_name = os.path.basename(frame_path(self.directory, n, "json"))
                raise CacheMismatch(f"{path} is not a frame this bake wrote (there is no {json_name} for it), so "
                                    f"it is left as it is; move it away or bake into another directory"
                                    f"{f' ({unreadable})' if unreadable else ''}")

    def _remove_stale_temporaries(self) -> None:
        """Temporaries of a killed bake (snow_NNNN.vdb.tmpPID): with the lock held, none is being written."""
        for name in os.listdir(self.directory):
            m = _OWN_FILE.match(name)
            if m and m.group(3):
                cache_files.unlink_quietly(os.path.join(self.directory, name))

    def _scan_convert(self) -> Any:
        """The scene's solid and its no-stick mask (or None), by a scan conversion that a cancel stops within
        SCAN_POLL seconds.

        OpenVDB's mesh-to-volume looks at the interrupter only between its steps, and some steps of a
        large scene cannot be interrupted (merging the voxelized triangles, classifying the band's signs:
        up to 1.24 s after a cancel on the issue's 100 m plane, measured). So the conversion runs in a thread of its own
        and the bake waits for it while watching the interrupter: once canceled, the bake ends at once and
        the conversion, which writes nothing, is left to stop at its next check, dropping its grid. The
        thread is not a daemon: an interpreter that exits meanwhile waits the moment it takes."""
        reused = self._estimate_scan()
        if reused is not None:
            return reused, self._no_stick()
        args = (self.meshes, self.settings["voxel_size"], self.half_width)
        if self.interrupter is None:
            return _core.scan_convert(*args), self._no_stick()
        scan = InThread("snowbuild-scan",
                         lambda: (_core.scan_convert(*args, interrupter=self.interrupter), self._no_stick()))
        try:
            while not scan.done.wait(SCAN_POLL):
                if self.interrupter.canceled:
                    raise _core.Cancelled("canceled during the scan conversion")
        except BaseException:
            self.interrupter.cancel()  # Ctrl-C in this thread, say: the conversion stops too
            raise
        return scan.result()

    def _estimate_scan(self) -> Any:
        """The estimate's scan conversion of these meshes, where it was the bake's own (the same voxel size
        and band: a probe of a small scene runs at the bake's resolution), else None. Converting the scene a
        second time cost the demo scene 0.13 s of its first frame's 0.4 s."""
        e = self.estimate
        if e is None or e.solid is None or e.probe_voxel_size != self.settings["voxel_size"]:
            return None
        if e.solid.voxel_size != self.settings["voxel_size"] or abs(e.solid.half_width - self.half_width) > 1e-4:
            return None
        return e.solid

    def _no_stick(self) -> Any:
        """Where snow does not stick (faces of block objects, faces outside a face mask), or None. Made from
        the meshes each time, a resume too: the digest holds the meshes' flags, so it is the same mask."""
        return _core.no_stick_mask(self.meshes, self.settings["voxel_size"], interrupter=self.interrupter)

    def _report_estimate(self, last: int) -> None:
        """Before the scan conversion: the estimate given, or made now when asked for (a refused probe is
        no reason to refuse the bake: the bake's own checks say why, with their own messages)."""
        if self.estimate is None and self._make_estimate:
            try:
                self.estimate = estimate_bake(self.meshes, self.settings, interrupter=self.interrupter)
            except (ValueError, RuntimeError) as error:
                if isinstance(error, _core.Cancelled):
                    raise
                self._emit("estimate", 0, last, message=f"no estimate: {error}")
                return
        if self.estimate is not None:
            self._emit("estimate", 0, last, message=self.estimate.summary())

    def _snapshot(self, sim: Any, frame: int, stats: Mapping[str, Any], timings: dict[str, float]) -> "_Snapshot":
        """What frame ``frame``'s files hold, copied out of ``sim``."""
        surface, solid, snow = sim.surface, sim.solid, sim.snow_layer()
        surface.name, solid.name, snow.name = "surface", "solid", "snow"
        return _Snapshot(frame, surface, solid, snow, sim.wind_state(), float(sim.emission_carry), dict(stats),
                         dict(timings))

    def _write_frame(self, snap: "_Snapshot") -> None:
        t0 = time.perf_counter()
        frame, stats, carry = snap.frame, snap.stats, snap.carry
        meta: dict[str, Any] = {"frame": int(frame), "emission_carry": carry, "scene_digest": self.digest,
                                "half_width": float(self.half_width)}
        for k, v in _compared(self.settings).items():
            if _scalar(v):
                meta[f"setting_{k}"] = v
        for k, v in stats.items():
            if _scalar(v):
                meta[f"stat_{k}"] = v
        for k, v in snap.timings.items():
            meta[f"time_{k}"] = float(v)
        # The wind field's state goes in a file of its own, so Blender's Volume object shows the snow
        # grids alone; a resumed bake warm-starts its next wind solve from it exactly as this one would.
        files = {}
        if snap.wind:
            _core.write_vdb(frame_path(self.directory, frame, "wind.vdb"), snap.wind, {"frame": int(frame)})
            files["wind.vdb"] = cache_files.file_binding(frame_path(self.directory, frame, "wind.vdb"))
        _core.write_vdb(frame_path(self.directory, frame, "vdb"), [snap.surface, snap.solid, snap.snow], meta)
        files["vdb"] = cache_files.file_binding(frame_path(self.directory, frame, "vdb"))
        timings = dict(snap.timings, write_seconds=time.perf_counter() - t0)
        _write_json_atomic(frame_path(self.directory, frame, "json"), {
            "format": FORMAT, "version": FORMAT_VERSION, "frame": int(frame), "settings": _compared(self.settings),
            "statistics": dict(stats), "timings": timings, "emission_carry": carry,
            "scene_digest": self.digest, "half_width": self.half_width, "files": files,
            "snowbuild_version": _core.__version__,
        })

    def _report_written(self, snap: "_Snapshot", last: int, result: "BakeResult") -> None:
        self._write_frame(snap)
        result.written.append(snap.frame)
        if snap.frame == 0:
            self._emit("frame", 0, last, snap.timings["scan_seconds"], {"active_voxels": snap.solid.active_voxel_count},
                       message="scene scan-converted")
        else:
            self._emit("frame", snap.frame, last, snap.timings["frame_seconds"], snap.stats)

    def _run_frame_writing(self, sim: Any, previous: Optional["_Snapshot"], last: int,
                           result: "BakeResult") -> tuple[dict, float]:
        """Run the simulation's next frame and return (its statistics, its seconds); meanwhile write and
        report the frame before it, if any (its grids are the engine's own, which the next frame leaves as
        they are while they are held: it runs on a copy). Its files then cost the bake no time of its own
        where the frame leaves a core free (the engine's serial parts), and it is reported as soon as they
        are whole, as before."""
        def frame() -> tuple[dict, float]:
            t0 = time.perf_counter()
            stats = sim.run_frame(self.interrupter)
            return stats, time.perf_counter() - t0

        if previous is None:
            return frame()
        return run_beside(frame, lambda: self._report_written(previous, last, result), self.interrupter,
                          "snowbuild-frame")

    def run(self, first: int = 1, last: Optional[int] = None) -> BakeResult:
        """Make frames first..last exist in the directory (last defaults to settings['frames']).

        Returns a BakeResult; a canceled bake returns one with canceled=True (nothing is raised for it).
        Raises CacheMismatch (a ValueError) when the directory holds another bake or a frame's VDB is not
        the one the bake wrote, CacheBusy when another bake is writing the directory, ValueError for bad
        settings, OSError when a file cannot be written (a full disk included).
        """
        if last is None:
            last = int(self.settings.get("frames", 0))
        for name, v in (("first", first), ("last", last)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"frame range: {name} frame must be a whole number >= 0, got {v!r}")
        if last < first:
            raise ValueError(f"frame range {first}-{last} is empty; the last frame must be >= the first")
        if os.path.lexists(self.directory) and not os.path.isdir(self.directory):
            raise ValueError(f"{self.directory} is a file, not a directory; give a directory for the frames")
        os.makedirs(self.directory, exist_ok=True)
        with cache_files.CacheLock(self.directory):
            return self._run_locked(first, last)

    def _run_locked(self, first: int, last: int) -> BakeResult:
        """run() while this bake holds the directory's lock: nothing else writes there meanwhile."""
        self._remove_stale_temporaries()
        k, frames = self._check_cache()
        for n in range(k + 1):
            _verify_frame_files(self.directory, n, frames[n], digest=n == k)  # frame k is read back
        self._refuse_foreign_frames(k, last)
        result = BakeResult(first, last, [], k if k >= 0 else None)
        if k >= last:
            result.message = f"frames {first}-{last} are already in {self.directory}"
            self._emit("up_to_date", k, last, message=result.message)
            return result
        if self.threads is not None:
            _core.set_thread_count(self.threads)
        settings = buildup_settings(self.settings)
        frame = k + 1
        to_write = None  # the last frame run, not yet written (written while the next one runs)
        try:
            if k >= 0:
                grids, _meta = _core.read_vdb(frame_path(self.directory, k, "vdb"))
                missing = [g for g in ("solid", "surface") if g not in grids]
                if missing:
                    raise CacheMismatch(f"{frame_path(self.directory, k, 'vdb')} has no grid "
                                        f"{', '.join(missing)}; free this cache and bake again")
                carry = float(frames[k].get("emission_carry", 0.0))
                wind_path = frame_path(self.directory, k, "wind.vdb")
                # Frame 0 is written before the first wind solve, so it has no wind state: a resume from it
                # solves the wind from scratch in frame 1, as the uninterrupted bake did.
                needs_wind = settings.wind_speed > 0 and k > 0
                wind = list(_core.read_vdb(wind_path)[0].values()) if needs_wind and os.path.exists(wind_path) \
                    else []
                if needs_wind and not wind:
                    raise CacheMismatch(f"{wind_path} is missing, so the wind cannot resume exactly; free this "
                                        f"cache and bake again")
                sim = _core.Simulation.restore(grids["solid"], grids["surface"], settings, k, carry, wind,
                                               no_stick=self._no_stick())
                del grids  # the simulation's own now: held here too, the next frame would run on a copy
                self._emit("resume", k, last, message=f"resuming after frame {k} in {self.directory}")
            else:
                frame = 0
                self._report_estimate(last)
                estimate = _core.estimate_scan_bytes(self.meshes, self.settings["voxel_size"], self.half_width)
                self._emit("scan", 0, last, message=f"scan-converting {len(self.meshes)} objects at voxel "
                                                    f"size {self.settings['voxel_size']:g} m (up to about "
                                                    f"{estimate / 2**20:.0f} MiB)")
                t0 = time.perf_counter()
                solid, no_stick = self._scan_convert()
                if self.interrupter is not None and self.interrupter.canceled:  # before frame 0's long write
                    raise _core.Cancelled("canceled after the scan conversion")
                solid.name = "solid"
                sim = _core.Simulation(solid, settings, no_stick=no_stick)
                scan_s = time.perf_counter() - t0
                to_write = self._snapshot(sim, 0, {}, {"scan_seconds": scan_s})
                frame = 1
            for frame in range(frame, last + 1):
                # Not beside a frame whose grids hold more than OVERLAP_MAX_VOXELS: the file's bytes and its
                # read-back would add to the next frame's peak memory. Written first and let go of, so the
                # frame runs on phi_D itself instead of a copy (107 MB on the 512^3 bunny).
                if to_write is not None and _active_voxels(to_write) > OVERLAP_MAX_VOXELS:
                    self._report_written(to_write, last, result)
                    to_write = None
                stats, run_s = self._run_frame_writing(sim, to_write, last, result)
                to_write = self._snapshot(sim, frame, stats, {"frame_seconds": run_s})
            if to_write is not None:
                self._report_written(to_write, last, result)
        except _core.Cancelled:
            result.canceled, result.canceled_at = True, frame
            result.message = f"canceled at frame {frame}"
            self._emit("canceled", frame, last, message=result.message)
            return result
        result.message = f"frames {first}-{last} are in {self.directory}"
        self._emit("done", last, last, message=result.message)
        return result
