"""What a cache directory holds, for the panel's one button: nothing, part of this bake, all of it, or a
bake with other settings. No bpy here.

The frame files and their rules belong to snowbuild.bake (snow_NNNN.vdb + .json; a frame whose JSON
exists is complete; frames 0..k contiguous). This module only reads them, and remembers the answer per
directory until the directory changes, because the panel asks on every redraw.
"""

import json
import os
import tempfile
from typing import NamedTuple, Optional

from . import native

FIRST_FILE = "snow_0000.vdb"
# Settings that say which frames to bake rather than what a frame holds (as snowbuild.bake compares them).
_NOT_COMPARED = ("frames",)


class CacheInfo(NamedTuple):
    last_frame: int  # frames 0..last_frame are complete; -1 when the directory holds none
    wanted: int  # the last frame the settings ask for
    mismatch: str  # "" or what differs between the cached frames' settings and the current ones

    @property
    def empty(self):
        return self.last_frame < 0

    @property
    def complete(self):
        return self.last_frame >= self.wanted and not self.mismatch

    @property
    def resumable(self):
        return 0 <= self.last_frame < self.wanted and not self.mismatch


_memo = {}


def inspect(directory, settings):
    """CacheInfo of ``directory`` for a bake with ``settings`` (a dict with 'frames')."""
    wanted = int(settings.get("frames", 0))
    try:
        stamp = os.stat(directory).st_mtime_ns
    except OSError:
        return CacheInfo(-1, wanted, "")
    key = (directory, stamp)
    if key not in _memo:
        _memo.clear()  # one directory at a time is what the panel shows
        k = native.submodule("bake").cached_frames(directory)
        _memo[key] = (k, _frame_settings(directory, k) if k >= 0 else {})
    k, cached = _memo[key]
    return CacheInfo(k, wanted, differences(cached, settings) if k >= 0 else "")


def _frame_settings(directory, frame):
    try:
        with open(os.path.join(directory, f"snow_{frame:04d}.json"), encoding="utf-8") as f:
            return json.load(f).get("settings", {})
    except (OSError, ValueError, AttributeError):
        return {}


def differences(cached, now):
    """'temperature: -5.0 in the cache, -8.0 now; …' for the compared settings that differ, else ''."""
    parts = []
    for key in sorted((set(cached) | set(now)) - set(_NOT_COMPARED)):
        a, b = cached.get(key, "(unset)"), now.get(key, "(unset)")
        if a != b:
            parts.append(f"{key}: {a!r} in the cache, {b!r} now")
    return "; ".join(parts)


def forget():
    """Drop the remembered answers (after the add-on itself changed a directory within one mtime tick)."""
    _memo.clear()


def check_writable(directory):
    """Create ``directory`` if needed and prove a file can be written there; OSError saying so if not."""
    try:
        os.makedirs(directory, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=directory, prefix=".snow_write_test_"):
            pass
    except OSError as error:
        reason = error.strerror or str(error)
        raise OSError(f"cannot write the cache directory {directory}: {reason}; choose another Cache "
                      f"directory") from None


def first_file(directory):
    return os.path.join(directory, FIRST_FILE)


def frame_range_text(info: Optional[CacheInfo]):
    if info is None or info.empty:
        return "no frames cached"
    return f"frames 0-{info.last_frame} of {info.wanted} cached"
