// Level set to polygons, for display (Blender mesh objects) and for tests.
#pragma once

#include <openvdb/openvdb.h>

#include <vector>

namespace snow {

/// A triangle mesh in world space; triangles wind counter-clockwise seen from outside.
struct TriangleMesh
{
    std::vector<openvdb::Vec3s> points;
    std::vector<openvdb::Vec3I> triangles;
};

/// Extract the iso-surface of @a grid at @a isovalue with OpenVDB's volumeToMesh; @a adaptivity in
/// [0, 1] merges flat regions into fewer polygons. Quads are split into triangles.
TriangleMesh meshLevelSet(const openvdb::FloatGrid& grid, double isovalue = 0.0, double adaptivity = 0.0);

} // namespace snow
