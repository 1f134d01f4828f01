"""Pictures a person can look at, without an imaging library: PNG files of depth maps.

Debian's Python has no PNG writer in the standard library; PNG is zlib-compressed rows, so a writer is a
few lines.
"""

from __future__ import annotations

import os
import struct
import zlib

import numpy as np


def write_png(path: str | os.PathLike, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 image (row 0 at the top) as an 8-bit RGB PNG, atomically."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"write_png needs an (H, W, 3) array, got shape {rgb.shape}")
    height, width, _ = rgb.shape

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    raw = b"".join(b"\x00" + rgb[row].tobytes() for row in range(height))  # filter type 0 per row
    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)) +
           chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
    temporary = f"{os.fspath(path)}.tmp{os.getpid()}"
    with open(temporary, "wb") as f:
        f.write(png)
    os.replace(temporary, path)


def depth_colors(depth: np.ndarray, vmax: float | None = None) -> np.ndarray:
    """Map a depth map (H, W) to colours: dark blue-grey for bare ground through white for the deepest."""
    depth = np.nan_to_num(np.asarray(depth, float), nan=0.0)
    top = float(vmax if vmax is not None else max(depth.max(), 1e-9))
    t = np.clip(depth / top, 0.0, 1.0)[..., None]
    bare = np.array([40.0, 50.0, 70.0])
    mid = np.array([90.0, 150.0, 220.0])
    deep = np.array([255.0, 255.0, 255.0])
    rgb = np.where(t < 0.5, bare + (mid - bare) * (t / 0.5), mid + (deep - mid) * ((t - 0.5) / 0.5))
    return rgb.astype(np.uint8)


def write_depth_png(path: str | os.PathLike, depth: np.ndarray, vmax: float | None = None, scale: int = 1) -> None:
    """A top-down depth map (rows = y, columns = x) as a PNG with +y up, each cell scale x scale pixels."""
    rgb = depth_colors(depth[::-1], vmax)
    if scale > 1:
        rgb = rgb.repeat(scale, axis=0).repeat(scale, axis=1)
    write_png(path, rgb)
