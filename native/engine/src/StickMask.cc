#include "snow/StickMask.h"

#include "snow/Error.h"

#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/util/Util.h>

#include <cmath>
#include <cstdint>
#include <limits>

namespace snow {

namespace _internal {

bool hasNonSticking(const Mesh& mesh)
{
    for (std::uint8_t s : mesh.sticks) {
        if (!s) return true;
    }
    return false;
}

// The unsigned distance to the mesh's faces within the band, and beside it the index of the nearest
// face (triangles first, then quads: Mesh::sticks's order).
openvdb::FloatGrid::Ptr nearestFaces(const Mesh& mesh, const openvdb::math::Transform& xform,
                                     openvdb::Int32Grid& index, Interrupter& interrupter)
{
    std::vector<openvdb::Vec3s> points(mesh.points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
        points[i] = openvdb::Vec3s(xform.worldToIndex(openvdb::Vec3d(mesh.points[i])));
    }
    std::vector<openvdb::Vec4I> faces;
    faces.reserve(mesh.triangles.size() + mesh.quads.size());
    for (const auto& t : mesh.triangles) faces.emplace_back(t[0], t[1], t[2], openvdb::util::INVALID_IDX);
    for (const auto& q : mesh.quads) faces.push_back(q);
    openvdb::tools::QuadAndTriangleDataAdapter<openvdb::Vec3s, openvdb::Vec4I> adapter(
        points.data(), points.size(), faces.data(), faces.size());
    const float band = float(kNoStickBandVoxels);
    return openvdb::tools::meshToVolume<openvdb::FloatGrid>(
        interrupter, adapter, xform, band, band, openvdb::tools::UNSIGNED_DISTANCE_FIELD, &index);
}

} // namespace _internal

bool anyNonSticking(const std::vector<Mesh>& meshes)
{
    for (const Mesh& mesh : meshes) {
        if (_internal::hasNonSticking(mesh)) return true;
    }
    return false;
}

openvdb::BoolGrid::Ptr buildNoStickMask(const std::vector<Mesh>& meshes, double voxelSize, Interrupter* interrupter)
{
    if (!std::isfinite(voxelSize) || voxelSize <= 0.0) {
        throw InvalidInput("voxel size must be a positive number of metres, got " + std::to_string(voxelSize));
    }
    for (const Mesh& mesh : meshes) validateMesh(mesh);
    if (!anyNonSticking(meshes)) return nullptr;
    Interrupter local;
    Interrupter& interrupt = interrupter ? *interrupter : local;
    const auto xform = openvdb::math::Transform::createLinearTransform(voxelSize);
    // Every mesh counts, sticking ones too: at the foot of a block object standing on receiving ground,
    // the ground is the nearer face and holds snow.
    openvdb::FloatGrid nearest(std::numeric_limits<float>::max());
    openvdb::BoolGrid::Ptr mask = openvdb::BoolGrid::create(false);
    mask->setTransform(xform->copy());
    mask->setName("no_stick");
    auto best = nearest.getAccessor();
    auto flag = mask->getAccessor();
    for (const Mesh& mesh : meshes) {
        throwIfCanceled(&interrupt);
        openvdb::Int32Grid index(openvdb::Int32(openvdb::util::INVALID_IDX));  // unset: as OpenVDB's own
        const auto distance = _internal::nearestFaces(mesh, *xform, index, interrupt);
        throwIfCanceled(&interrupt);
        auto faceOf = index.getConstAccessor();
        for (auto it = distance->cbeginValueOn(); it; ++it) {
            const openvdb::Coord ijk = it.getCoord();
            if (!(*it < best.getValue(ijk))) continue;
            best.setValue(ijk, *it);
            const std::size_t face = std::size_t(faceOf.getValue(ijk));
            const bool sticks = mesh.sticks.empty() || face >= mesh.sticks.size() || mesh.sticks[face];
            if (sticks) flag.setValueOff(ijk, false);
            else flag.setValueOn(ijk, true);
        }
    }
    mask->pruneGrid();
    return mask;
}

bool sticksAt(const openvdb::BoolGrid& noStick, const openvdb::FloatGrid& solid, const openvdb::Vec3d& x)
{
    if (!noStick.tree().isValueOn(noStick.transform().worldToIndexCellCentered(x))) return true;
    const double phi = openvdb::tools::BoxSampler::sample(solid.tree(), solid.transform().worldToIndex(x));
    return phi > kBareSurfaceVoxels * solid.voxelSize()[0];
}

} // namespace snow
