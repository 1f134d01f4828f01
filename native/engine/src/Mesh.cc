#include "snow/Mesh.h"

#include "snow/Error.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>

namespace snow {

namespace {

std::string quoted(const Mesh& mesh) { return "'" + mesh.name + "'"; }

template<typename FaceT>
void checkIndices(const Mesh& mesh, const std::vector<FaceT>& faces, int corners, const char* kind)
{
    const std::size_t n = mesh.points.size();
    for (std::size_t f = 0; f < faces.size(); ++f) {
        for (int c = 0; c < corners; ++c) {
            if (faces[f][c] >= n) {
                throw InvalidInput("mesh " + quoted(mesh) + ": " + kind + " " + std::to_string(f) +
                    " uses vertex " + std::to_string(faces[f][c]) + " but the mesh has only " +
                    std::to_string(n) + " vertices; fix the face indices");
            }
        }
    }
}

} // namespace

void validateMesh(const Mesh& mesh)
{
    if (mesh.points.empty() || (mesh.triangles.empty() && mesh.quads.empty())) {
        throw InvalidInput("mesh " + quoted(mesh) + " is empty (" + std::to_string(mesh.points.size()) +
            " vertices, " + std::to_string(mesh.triangles.size() + mesh.quads.size()) +
            " faces); give it faces or leave it out");
    }
    for (std::size_t i = 0; i < mesh.points.size(); ++i) {
        const auto& p = mesh.points[i];
        if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) {
            throw InvalidInput("mesh " + quoted(mesh) + ": vertex " + std::to_string(i) +
                " has a NaN or infinite coordinate; fix or remove it");
        }
    }
    const std::size_t faces = mesh.triangles.size() + mesh.quads.size();
    if (!mesh.sticks.empty() && mesh.sticks.size() != faces) {
        throw InvalidInput("mesh " + quoted(mesh) + ": its sticks list has " + std::to_string(mesh.sticks.size()) +
            " entries for " + std::to_string(faces) + " faces; give one per face (triangles, then quads) or none");
    }
    checkIndices(mesh, mesh.triangles, 3, "triangle");
    checkIndices(mesh, mesh.quads, 4, "quad");
    // Only degenerate faces (all corners on a line or a point): scan conversion would make a blob of
    // the band around them, snow on something that is not there.
    if (!(surfaceArea(mesh) > 0.0)) {
        throw InvalidInput("mesh " + quoted(mesh) + " has no area: each of its " +
            std::to_string(mesh.triangles.size() + mesh.quads.size()) + " faces is degenerate (its corners "
            "lie on a line or a point); fix the mesh or leave it out");
    }
}

MeshTopology analyzeTopology(const Mesh& mesh)
{
    std::vector<std::uint64_t> edges;
    edges.reserve(mesh.triangles.size() * 3 + mesh.quads.size() * 4);
    auto add = [&edges](std::uint32_t a, std::uint32_t b) {
        if (a == b) return;  // a collapsed edge of a degenerate face joins nothing
        if (a > b) std::swap(a, b);
        edges.push_back((std::uint64_t(a) << 32) | b);
    };
    for (const auto& t : mesh.triangles) {
        add(t[0], t[1]); add(t[1], t[2]); add(t[2], t[0]);
    }
    for (const auto& q : mesh.quads) {
        add(q[0], q[1]); add(q[1], q[2]); add(q[2], q[3]); add(q[3], q[0]);
    }
    std::sort(edges.begin(), edges.end());

    MeshTopology topology;
    for (std::size_t i = 0; i < edges.size();) {
        std::size_t j = i;
        while (j < edges.size() && edges[j] == edges[i]) ++j;
        const std::size_t uses = j - i;
        ++topology.edges;
        if (uses == 1) ++topology.boundaryEdges;
        if (uses > 2) ++topology.nonManifoldEdges;
        i = j;
    }
    return topology;
}

double surfaceArea(const Mesh& mesh)
{
    auto triangleArea = [&mesh](std::uint32_t a, std::uint32_t b, std::uint32_t c) {
        const openvdb::Vec3d pa(mesh.points[a]), pb(mesh.points[b]), pc(mesh.points[c]);
        return 0.5 * (pb - pa).cross(pc - pa).length();
    };
    double area = 0.0;
    for (const auto& t : mesh.triangles) area += triangleArea(t[0], t[1], t[2]);
    for (const auto& q : mesh.quads) area += triangleArea(q[0], q[1], q[2]) + triangleArea(q[0], q[2], q[3]);
    return area;
}

openvdb::BBoxd worldBounds(const Mesh& mesh)
{
    openvdb::BBoxd box;
    for (const auto& p : mesh.points) box.expand(openvdb::Vec3d(p));
    return box;
}

} // namespace snow
