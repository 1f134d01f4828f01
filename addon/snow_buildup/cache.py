"""What a cache directory holds, for the panel's one button: nothing, part of this bake, all of it, or a
bake of other settings or objects; and moving a cache's files elsewhere. No bpy here.

The frame files, their rules and the answer belong to snowbuild.bake (inspect(): the same check Bake
makes before it resumes). This module only remembers that answer per directory until the directory
changes, because the panel asks on every redraw.
"""

import errno
import os
import shutil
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


def move_frames(source, target):
    """Move the files a bake wrote in ``source`` (frames 0..k: snow_NNNN.vdb, .wind.vdb, .json) to
    ``target``, and nothing else; returns how many files moved.

    Every file is in ``target`` before any leaves ``source``, so a failure midway loses nothing. ValueError,
    with both left as they are, when ``target`` already holds snow files (another bake's, never merged
    with these); RuntimeError (CacheBusy) when a bake writes either directory.
    """
    bake, files = native.submodule("bake"), native.submodule("cache_files")
    last = bake.cached_frames(source)
    if last < 0:
        return 0
    names = [os.path.basename(bake.frame_path(source, n, ext)) for n in range(last + 1)
             for ext in ("json", "vdb", "wind.vdb") if os.path.isfile(bake.frame_path(source, n, ext))]
    if os.path.isdir(target):
        theirs = sorted(n for n in os.listdir(target) if n.startswith("snow_") and n != files.LOCK_NAME)
        if theirs:
            raise ValueError(f"{target} already holds snow files ({theirs[0]} ...)")
    os.makedirs(target, exist_ok=True)
    with files.CacheLock(source), files.CacheLock(target):
        done = []
        try:
            for name in names:
                _copy_new(os.path.join(source, name), os.path.join(target, name))
                done.append(os.path.join(target, name))
        except OSError:
            for path in done:
                files.unlink_quietly(path)
            raise
        for name in names:
            files.unlink_quietly(os.path.join(source, name))
    try:
        os.rmdir(source)  # only if it is empty now: someone else's files stay, and so does the folder
    except OSError:
        pass
    return len(names)


def _copy_new(source, target):
    """``target`` becomes a copy of ``source`` (a hard link where both are on one file system); never
    replaces a file already called ``target``."""
    try:
        os.link(source, target)
        return
    except OSError as error:
        if error.errno not in (errno.EXDEV, errno.EPERM, errno.EMLINK, errno.ENOTSUP):
            raise
    # The temporary's name is one a bake removes as a killed bake's leftover (snow_NNNN.vdb.tmpPID).
    temporary = f"{target}.tmp{os.getpid()}"
    with open(source, "rb") as src, open(temporary, "xb") as dst:
        shutil.copyfileobj(src, dst, 1 << 20)
        dst.flush()
        os.fsync(dst.fileno())
    try:
        if os.path.getsize(temporary) != os.path.getsize(source):
            raise OSError(f"copying {source} to {target} wrote {os.path.getsize(temporary)} bytes")
        os.link(temporary, target)
    finally:
        os.remove(temporary)
