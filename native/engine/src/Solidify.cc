#include "snow/Mesh.h"

#include <algorithm>
#include <cstdint>
#include <unordered_map>

namespace snow {

namespace _internal {

using openvdb::Vec3d;

struct Corners
{
    std::uint32_t index[4];
    int count;
};

std::vector<Corners> facesOf(const Mesh& mesh)
{
    std::vector<Corners> faces;
    faces.reserve(mesh.triangles.size() + mesh.quads.size());
    for (const auto& t : mesh.triangles) faces.push_back({{t[0], t[1], t[2], 0}, 3});
    for (const auto& q : mesh.quads) faces.push_back({{q[0], q[1], q[2], q[3]}, 4});
    return faces;
}

// Twice the area-weighted normal of a face (quads split along their first diagonal, as scan conversion does).
Vec3d weightedNormal(const Mesh& mesh, const Corners& f)
{
    const Vec3d a(mesh.points[f.index[0]]);
    Vec3d n(0.0);
    for (int c = 1; c + 1 < f.count; ++c) {
        n += (Vec3d(mesh.points[f.index[c]]) - a).cross(Vec3d(mesh.points[f.index[c + 1]]) - a);
    }
    return n;
}

std::uint64_t key(std::uint32_t from, std::uint32_t to) { return (std::uint64_t(from) << 32) | to; }

// Directed edges of the faces, each with its use count; empty when two faces run along an edge the same
// way or a third face joins it (the faces cannot be oriented, or the sheet is not manifold).
std::unordered_map<std::uint64_t, int> orientedEdges(const std::vector<Corners>& faces)
{
    std::unordered_map<std::uint64_t, int> edges;
    for (const Corners& f : faces) {
        for (int c = 0; c < f.count; ++c) {
            const std::uint32_t a = f.index[c], b = f.index[(c + 1) % f.count];
            if (a == b) continue;
            if (++edges[key(a, b)] > 1) return {};
        }
    }
    return edges;
}

} // namespace _internal

std::optional<Mesh> solidify(const Mesh& open, double thickness)
{
    using namespace _internal;
    std::vector<Corners> faces = facesOf(open);
    Vec3d total(0.0);
    for (const Corners& f : faces) total += weightedNormal(open, f);
    // The faces of a ground plane turned over point down; flip them so the solid lies below the surface.
    if (total.z() < 0.0) {
        for (Corners& f : faces) std::reverse(f.index, f.index + f.count);
    }
    const auto edges = orientedEdges(faces);
    if (edges.empty()) return std::nullopt;

    const std::size_t n = open.points.size();
    std::vector<Vec3d> normals(n, Vec3d(0.0));
    for (const Corners& f : faces) {
        const Vec3d w = weightedNormal(open, f);
        for (int c = 0; c < f.count; ++c) normals[f.index[c]] += w;
    }
    Mesh solid;
    solid.name = open.name;
    solid.points = open.points;
    solid.points.reserve(2 * n);
    for (std::size_t i = 0; i < n; ++i) {
        const double length = normals[i].length();
        // A vertex of degenerate faces only has no normal; straight down is as good a side as any.
        const Vec3d outward = length > 0.0 ? normals[i] / length : Vec3d(0.0, 0.0, 1.0);
        solid.points.emplace_back(Vec3d(open.points[i]) - thickness * outward);
    }
    const auto lower = [n](std::uint32_t i) { return std::uint32_t(i + n); };
    for (const Corners& f : faces) {
        const auto* i = f.index;
        if (f.count == 3) {
            solid.triangles.emplace_back(i[0], i[1], i[2]);
            solid.triangles.emplace_back(lower(i[2]), lower(i[1]), lower(i[0]));
        } else {
            solid.quads.emplace_back(i[0], i[1], i[2], i[3]);
            solid.quads.emplace_back(lower(i[3]), lower(i[2]), lower(i[1]), lower(i[0]));
        }
        // A rim edge (no face runs back along it) gets a side wall from the surface down to its copy.
        for (int c = 0; c < f.count; ++c) {
            const std::uint32_t a = i[c], b = i[(c + 1) % f.count];
            if (a != b && edges.find(key(b, a)) == edges.end()) {
                solid.quads.emplace_back(b, a, lower(a), lower(b));
            }
        }
    }
    return solid;
}

} // namespace snow
