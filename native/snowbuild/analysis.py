"""Measurements of a snow surface for tests, benchmarks and reports: depth maps and stability.

Pure numpy over LevelSet.sample(); no Blender, no plotting.
"""

from __future__ import annotations

import numpy as np

from ._core import LevelSet, angle_of_repose


def top_surface_height(level_set: LevelSet, xs, ys, z_range: tuple[float, float], dz: float) -> np.ndarray:
    """Height of the first surface met coming down from z_range[1] above each (x, y); NaN if none.

    Returns an array of shape (len(ys), len(xs)); the crossing is located by linear interpolation
    between the two samples that bracket it. Sampled a few rows at a time, so memory stays bounded
    (a 160 x 160 map through 2000 levels at once took 4.7 GB).
    """
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    zs = np.arange(z_range[1], z_range[0] - dz, -dz)
    rows_per_chunk = max(1, 500_000 // max(1, len(xs) * len(zs)))
    return np.concatenate([_top_rows(level_set, xs, ys[i:i + rows_per_chunk], zs, dz)
                           for i in range(0, len(ys), rows_per_chunk)], axis=0)


def _top_rows(level_set: LevelSet, xs: np.ndarray, ys: np.ndarray, zs: np.ndarray, dz: float) -> np.ndarray:
    gx, gy, gz = np.meshgrid(xs, ys, zs, indexing="xy")
    phi = level_set.sample(np.stack([gx.ravel(), gy.ravel(), gz.ravel()], -1)).reshape(gx.shape)
    inside = phi <= 0.0
    first = np.argmax(inside, axis=2)
    found = inside.any(axis=2) & (first > 0)
    k = np.clip(first, 1, len(zs) - 1)
    rows, cols = np.indices(first.shape)
    above, below = phi[rows, cols, k - 1], phi[rows, cols, k]
    t = above / np.where(above - below == 0, 1.0, above - below)
    height = zs[k - 1] - t * dz
    return np.where(found, height, np.nan)


def snow_depth_map(surface: LevelSet, solid: LevelSet, xs, ys, z_range, dz) -> np.ndarray:
    """Vertical snow depth seen from above: top of phi_D minus top of phi_S (0 where no snow)."""
    top = top_surface_height(surface, xs, ys, z_range, dz)
    ground = top_surface_height(solid, xs, ys, z_range, dz)
    return np.nan_to_num(top - ground, nan=0.0)


def face_angles(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-triangle (angle of the normal above the horizontal plane in degrees, area, centre)."""
    a, b, c = (vertices[triangles[:, i]].astype(float) for i in range(3))
    cross = np.cross(b - a, c - a)
    area2 = np.linalg.norm(cross, axis=1)
    ok = area2 > 0
    normal_z = np.where(ok, cross[:, 2] / np.where(ok, area2, 1.0), 0.0)
    return np.degrees(np.arcsin(np.clip(normal_z, -1, 1))), 0.5 * area2, (a + b + c) / 3.0


def unstable_snow_fraction(surface: LevelSet, solid: LevelSet, temperature: float,
                           tolerance_deg: float = 3.0, clear_voxels: float = 1.0) -> tuple[float, float]:
    """Fraction of the snow surface's area steeper than the angle of repose allows by more than
    tolerance_deg, and the snow area (m^2) it was measured over.

    The snow surface is the part of phi_D lying more than clear_voxels voxels outside phi_S, so bare
    object surfaces (which need not be stable) are not counted.
    """
    verts, tris = surface.to_mesh()
    if len(tris) == 0:
        return 0.0, 0.0
    angle, area, centre = face_angles(verts, tris)
    on_snow = solid.sample(centre) > clear_voxels * surface.voxel_size
    snow_area = float(area[on_snow].sum())
    if snow_area == 0.0:
        return 0.0, 0.0
    steep = on_snow & (angle < angle_of_repose(temperature) - tolerance_deg)
    return float(area[steep].sum()) / snow_area, snow_area
