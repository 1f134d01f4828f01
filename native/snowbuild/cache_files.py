"""Durable files in a cache directory: one writer at a time, temporaries that never follow a planted link,
and the binding of a frame's JSON to the exact VDB bytes it describes. No bpy here.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import stat
from typing import Any, Mapping, Optional

LOCK_NAME = "snow_cache.lock"
_CHUNK = 1 << 20


class CacheBusy(RuntimeError):
    """Another process (or another bake in this one) is writing the cache directory."""


class CacheLock:
    """An advisory lock (flock) on ``DIR/snow_cache.lock`` for the whole of a bake or a free.

    The kernel drops it when its holder exits, however it exits, so a lock left by a killed bake is taken
    over by the next one without a stale-lock check. The file holds the holder's PID for the message a
    second bake gets, and goes when the holder is done (a taker checks it locked the file still under
    that name, so one unlinked meanwhile is never shared).
    """

    def __init__(self, directory: str):
        self.directory = directory
        self.path = os.path.join(directory, LOCK_NAME)
        self._fd: Optional[int] = None

    def __enter__(self) -> "CacheLock":
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read_pid(fd)
                os.close(fd)
                who = f"process {holder}" if holder else "another bake"
                raise CacheBusy(f"{self.directory} is being written by {who}; wait for that bake to finish "
                                f"or stop it, or choose another cache directory") from None
            except OSError:
                os.close(fd)
                raise
            if _same_file(fd, self.path):
                break
            os.close(fd)  # its holder removed it between our open and our lock: take the new one
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def __exit__(self, *_exc: Any) -> None:
        if self._fd is not None:
            unlink_quietly(self.path)  # before the unlock: a taker then finds the name gone or new
            os.close(self._fd)  # closing the descriptor releases the flock
            self._fd = None


def _same_file(fd: int, path: str) -> bool:
    try:
        a, b = os.fstat(fd), os.stat(path, follow_symlinks=False)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def busy(directory: str) -> str:
    """Why a bake could not start in ``directory`` now ("" when no one holds its lock): so a caller can
    refuse at once, before exporting or scan-converting anything."""
    try:
        with CacheLock(directory):
            return ""
    except CacheBusy as error:
        return str(error)
    except OSError:  # cannot even create the lock file: the bake's own write will say why
        return ""


def _read_pid(fd: int) -> Optional[int]:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        return int(text) if text.isdigit() else None
    except OSError:
        return None


def create_exclusive(path: str) -> int:
    """A new file at ``path`` that is ours alone (O_EXCL | O_NOFOLLOW): a leftover of that name (a killed
    bake's temporary or a planted link) is unlinked, never followed."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
    try:
        return os.open(path, flags, 0o644)
    except FileExistsError:
        os.unlink(path)
        return os.open(path, flags, 0o644)


def write_json_atomic(path: str, data: Mapping[str, Any]) -> None:
    """Write ``data`` as JSON under ``path`` whole or not at all: an exclusive temporary, fsync'ed, read
    back, renamed into place, the directory synced."""
    text = json.dumps(data, indent=1, sort_keys=True, allow_nan=False) + "\n"
    tmp = f"{path}.tmp{os.getpid()}"
    fd = create_exclusive(tmp)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        with open(tmp, encoding="utf-8") as f:
            if f.read() != text:
                raise OSError(errno.EIO, f"{tmp} did not read back as written; check the disk")
        os.replace(tmp, path)
        sync_directory(os.path.dirname(path) or ".")
    except OSError as error:
        unlink_quietly(tmp)
        raise OSError(error.errno, f"cannot write {path}: {error.strerror or error}") from None
    except BaseException:
        unlink_quietly(tmp)
        raise


def sync_directory(directory: str) -> None:
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def file_binding(path: str, digest: bool = True) -> dict[str, Any]:
    """{"size": bytes, "sha256": hex} of a regular file (never through a link); sha256 left out unless
    ``digest``."""
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    try:
        size = os.fstat(fd).st_size
        binding: dict[str, Any] = {"size": size}
        if digest:
            h = hashlib.sha256()
            while chunk := os.read(fd, _CHUNK):
                h.update(chunk)
            binding["sha256"] = h.hexdigest()
        return binding
    finally:
        os.close(fd)


def binding_differs(path: str, expected: Mapping[str, Any], digest: bool = True) -> str:
    """Why the file at ``path`` is not the one ``expected`` binds ("" when it is; "missing" when absent)."""
    try:
        got = file_binding(path, digest=digest and "sha256" in expected)
    except FileNotFoundError:
        return "missing"
    except OSError as error:
        return f"unreadable ({error.strerror or error})"
    if got["size"] != expected.get("size"):
        return f"{got['size']} bytes where the bake wrote {expected.get('size')}"
    if "sha256" in got and got["sha256"] != expected.get("sha256"):
        return "its contents differ from what the bake wrote"
    return ""


def read_small_file(path: str, limit: int) -> Optional[bytes]:
    """The bytes of ``path`` when it is a regular file of at most ``limit`` bytes, else None: a link is not
    followed, a FIFO or device is not waited on or read, and a huge file is not read at all. For files of
    unknown origin under a frame's name, which must cost no more to look at than the bake's own."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_size > limit:
            return None
        chunks, left = [], limit + 1
        while left > 0 and (chunk := os.read(fd, min(left, _CHUNK))):
            chunks.append(chunk)
            left -= len(chunk)
        data = b"".join(chunks)
        return data if len(data) <= limit else None  # grew while being read
    except OSError:
        return None
    finally:
        os.close(fd)


def unlink_quietly(path: str) -> None:
    """Remove a file if it is there (a link itself, never its target)."""
    try:
        os.unlink(path)
    except OSError:
        pass
