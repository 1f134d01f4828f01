"""Procedural meshes for the Python tier: numbers known in closed form."""

import numpy as np
import pytest

import snowbuild


def uv_sphere(radius=1.0, centre=(0.0, 0.0, 0.0), rings=96, segments=192):
    """Closed, manifold UV sphere as (vertices, triangles, quads)."""
    theta = np.pi * np.arange(1, rings) / rings
    phi = 2 * np.pi * np.arange(segments) / segments
    t, p = np.meshgrid(theta, phi, indexing="ij")
    ring_pts = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    verts = np.vstack([[0, 0, 1], ring_pts, [0, 0, -1]]) * radius + np.asarray(centre)
    south = len(verts) - 1

    def ring(r, s):
        return 1 + (r - 1) * segments + s % segments

    s = np.arange(segments)
    tris = np.vstack([np.stack([np.zeros_like(s), ring(1, s), ring(1, s + 1)], -1),
                      np.stack([np.full_like(s, south), ring(rings - 1, s + 1), ring(rings - 1, s)], -1)])
    r, s = np.meshgrid(np.arange(1, rings - 1), s, indexing="ij")
    quads = np.stack([ring(r, s), ring(r + 1, s), ring(r + 1, s + 1), ring(r, s + 1)], -1).reshape(-1, 4)
    return verts, tris, quads


def box(lo=(0.0, 0.0, 0.0), hi=(1.0, 1.0, 1.0)):
    """Axis-aligned box as (vertices, quads), outward winding."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    verts = np.array([[hi[0] if i & 1 else lo[0], hi[1] if i & 2 else lo[1], hi[2] if i & 4 else lo[2]]
                      for i in range(8)])
    quads = np.array([[0, 2, 3, 1], [0, 1, 5, 4], [0, 4, 6, 2], [1, 3, 7, 5], [2, 6, 7, 3], [4, 5, 7, 6]])
    return verts, quads


def plane(size=2.0, z=0.0):
    """A single open quad, as a Blender ground plane is."""
    h = size / 2
    verts = np.array([[-h, -h, z], [h, -h, z], [h, h, z], [-h, h, z]])
    return verts, np.array([[0, 1, 2, 3]])


def polyhedron_volume(verts, tris):
    a, b, c = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


@pytest.fixture(scope="session")
def sphere_mesh():
    v, t, q = uv_sphere()
    return snowbuild.Mesh("sphere", v, t, q)


@pytest.fixture(scope="session")
def sphere_level_set(sphere_mesh):
    return snowbuild.scan_convert([sphere_mesh], voxel_size=0.02)


@pytest.fixture
def box_mesh():
    v, q = box()
    return snowbuild.Mesh("box", v, quads=q)
