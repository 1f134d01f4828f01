// Input meshes for scan conversion: world-space vertices with triangles and quads, plus the checks that
// make a bad mesh a clear error instead of a wrong level set.
#pragma once

#include <openvdb/Types.h>

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace snow {

/// A polygon mesh in world space (metres, Z up). The name is used in every error message about it.
struct Mesh
{
    std::string name;
    std::vector<openvdb::Vec3s> points;
    std::vector<openvdb::Vec3I> triangles;
    std::vector<openvdb::Vec4I> quads;
    /// Per face, triangles first and then quads: 0 where snow does not stick (the face still blocks snow
    /// and wind; see StickMask.h). Empty: snow may stick on every face.
    std::vector<std::uint8_t> sticks;
};

/// Edge-use counts of a mesh: a closed, manifold mesh has every edge used by exactly two faces.
struct MeshTopology
{
    std::size_t edges = 0;             ///< distinct undirected edges
    std::size_t boundaryEdges = 0;     ///< edges used by one face (holes, open sheets)
    std::size_t nonManifoldEdges = 0;  ///< edges used by three or more faces
    bool closed() const { return boundaryEdges == 0 && nonManifoldEdges == 0; }
};

/// Throw InvalidInput, naming the mesh, when it is empty, has non-finite coordinates, indices outside
/// its vertex array, or a sticks list that is neither empty nor one entry per face.
void validateMesh(const Mesh& mesh);

/// Count boundary and non-manifold edges. Vertices are matched by index, so a mesh whose faces do not
/// share vertices (a triangle soup) counts as open.
MeshTopology analyzeTopology(const Mesh& mesh);

/// World-space surface area of the mesh (quads split along their first diagonal).
double surfaceArea(const Mesh& mesh);

/// The open sheet @a open closed into a solid @a thickness metres thick behind its faces, as Blender's
/// Solidify modifier does: its own faces stay where they are, so snow rests on a ground plane's surface
/// rather than on a shell around it. Faces that mostly point down are flipped first (a plane turned
/// over). std::nullopt when the faces cannot be oriented consistently or an edge joins three faces.
std::optional<Mesh> solidify(const Mesh& open, double thickness);

/// Axis-aligned world-space bounds of the mesh's vertices.
openvdb::BBoxd worldBounds(const Mesh& mesh);

} // namespace snow
