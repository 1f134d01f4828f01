#include "snow/Meshing.h"

#include "snow/Error.h"

#include <openvdb/tools/VolumeToMesh.h>

#include <cmath>

namespace snow {

TriangleMesh meshLevelSet(const openvdb::FloatGrid& grid, double isovalue, double adaptivity)
{
    if (!std::isfinite(adaptivity) || adaptivity < 0.0 || adaptivity > 1.0) {
        throw InvalidInput("adaptivity must lie in [0, 1], got " + std::to_string(adaptivity));
    }
    if (!std::isfinite(isovalue)) throw InvalidInput("isovalue must be finite");
    TriangleMesh mesh;
    std::vector<openvdb::Vec4I> quads;
    openvdb::tools::volumeToMesh(grid, mesh.points, mesh.triangles, quads, isovalue, adaptivity);
    mesh.triangles.reserve(mesh.triangles.size() + 2 * quads.size());
    for (const auto& q : quads) {
        mesh.triangles.emplace_back(q[0], q[1], q[2]);
        mesh.triangles.emplace_back(q[0], q[2], q[3]);
    }
    // volumeToMesh winds faces clockwise seen from outside; flip to the usual counter-clockwise order.
    for (auto& t : mesh.triangles) std::swap(t[1], t[2]);
    return mesh;
}

} // namespace snow
