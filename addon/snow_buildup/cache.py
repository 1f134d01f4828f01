"""What a cache directory holds, for the panel's one button: nothing, part of this bake, all of it, or a
bake of other settings or objects. No bpy here.

The frame files, their rules and the answer belong to snowbuild.bake (inspect(): the same check Bake
makes before it resumes). This module only remembers that answer per directory until the directory
changes, because the panel asks on every redraw.
"""

import os
import tempfile
from typing import Optional

from . import native

_memo = {}


def inspect(directory, settings, digest=None):
    """snowbuild.bake.inspect(directory, settings, digest): a CacheState (last_frame, wanted, mismatch;
    empty, complete, resumable), remembered until the directory's mtime or the question changes."""
    try:
        stamp = os.stat(directory).st_mtime_ns
    except OSError:
        stamp = None
    key = (directory, stamp, tuple(sorted(settings.items())), digest)
    if key not in _memo:
        _memo.clear()  # one directory at a time is what the panel shows
        _memo[key] = native.submodule("bake").inspect(directory, settings, digest)
    return _memo[key]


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
    return native.submodule("bake").frame_path(directory, 0)


def frame_range_text(info: Optional["snowbuild.bake.CacheState"]):
    if info is None or info.empty:
        return "no frames cached"
    return f"frames 0-{info.last_frame} of {info.wanted} cached"
