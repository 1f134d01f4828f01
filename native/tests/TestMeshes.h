// Procedural meshes shared by the engine tests.
#pragma once

#include "snow/Mesh.h"

#include <cmath>

namespace snow::test {

/// Axis-aligned box with outward quads; drop a face to make it open.
inline Mesh box(const openvdb::Vec3s& lo, const openvdb::Vec3s& hi, bool dropTop = false)
{
    Mesh m;
    m.name = dropTop ? "open_box" : "box";
    for (int i = 0; i < 8; ++i) {
        m.points.emplace_back(i & 1 ? hi[0] : lo[0], i & 2 ? hi[1] : lo[1], i & 4 ? hi[2] : lo[2]);
    }
    m.quads = {{0, 2, 3, 1}, {0, 1, 5, 4}, {0, 4, 6, 2}, {1, 3, 7, 5}, {2, 6, 7, 3}};
    if (!dropTop) m.quads.push_back({4, 5, 7, 6});
    return m;
}

/// UV sphere of @a radius at @a centre, closed and manifold (poles shared).
inline Mesh sphere(double radius, const openvdb::Vec3d& centre, int rings = 48, int segments = 96)
{
    Mesh m;
    m.name = "sphere";
    m.points.emplace_back(centre + openvdb::Vec3d(0, 0, radius));
    for (int r = 1; r < rings; ++r) {
        const double theta = M_PI * r / rings;
        for (int s = 0; s < segments; ++s) {
            const double phi = 2 * M_PI * s / segments;
            m.points.emplace_back(centre + radius * openvdb::Vec3d(std::sin(theta) * std::cos(phi),
                                                                   std::sin(theta) * std::sin(phi),
                                                                   std::cos(theta)));
        }
    }
    m.points.emplace_back(centre - openvdb::Vec3d(0, 0, radius));
    const auto ring = [segments](int r, int s) { return openvdb::Index32(1 + (r - 1) * segments + s % segments); };
    const openvdb::Index32 south = openvdb::Index32(m.points.size() - 1);
    for (int s = 0; s < segments; ++s) {
        m.triangles.emplace_back(0, ring(1, s), ring(1, s + 1));
        m.triangles.emplace_back(south, ring(rings - 1, s + 1), ring(rings - 1, s));
        for (int r = 1; r < rings - 1; ++r) {
            m.quads.emplace_back(ring(r, s), ring(r + 1, s), ring(r + 1, s + 1), ring(r, s + 1));
        }
    }
    return m;
}

} // namespace snow::test
