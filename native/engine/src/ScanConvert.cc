#include "snow/ScanConvert.h"

#include "snow/Error.h"

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/LevelSetRebuild.h>
#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/Statistics.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace snow {

namespace _internal {

// Bytes per voxel of the band, with room for OpenVDB's leaf granularity and the Int32 index grid that
// meshToVolume builds beside the distances (measured: 15-70 B per active voxel, depending on band).
constexpr double kBytesPerBandVoxel = 24.0;
constexpr double kLeafPaddingVoxels = 8.0;

std::string gib(double bytes)
{
    char text[32];
    std::snprintf(text, sizeof text, "%.2f GiB", bytes / double(1u << 30));
    return text;
}

void validateOptions(const ScanOptions& o)
{
    if (!std::isfinite(o.voxelSize) || o.voxelSize <= 0.0) {
        throw InvalidInput("voxel size must be a positive number of metres, got " +
                           std::to_string(o.voxelSize));
    }
    if (!std::isfinite(o.halfWidthVoxels) || o.halfWidthVoxels < 2.0) {
        throw InvalidInput("narrow-band half width must be at least 2 voxels, got " +
                           std::to_string(o.halfWidthVoxels));
    }
    if (!std::isfinite(o.solidifyVoxels) || o.solidifyVoxels <= 0.0) {
        throw InvalidInput("thickness for open meshes must be > 0 voxels, got " +
                           std::to_string(o.solidifyVoxels));
    }
    if (!std::isfinite(o.shellOffsetVoxels) || o.shellOffsetVoxels <= 0.0) {
        throw InvalidInput("shell offset for open meshes must be > 0 voxels, got " +
                           std::to_string(o.shellOffsetVoxels));
    }
}

// Index coordinates are 32-bit: refuse a scene so large against its voxel size that they overflow.
void checkExtent(const Mesh& mesh, double voxelSize)
{
    const openvdb::BBoxd box = worldBounds(mesh);
    double reach = 0.0;
    for (int axis = 0; axis < 3; ++axis) {
        reach = std::max({reach, std::abs(box.min()[axis]), std::abs(box.max()[axis])});
    }
    reach /= voxelSize;
    if (reach > double(1 << 28)) {
        throw ResourceLimit("mesh '" + mesh.name + "' reaches " + std::to_string(reach) +
            " voxels from the origin, beyond the grid's index range; use a larger voxel size or move "
            "the scene nearer the origin");
    }
}

openvdb::FloatGrid::Ptr closedMeshToLevelSet(const Mesh& mesh, const openvdb::math::Transform& xform,
                                             const ScanOptions& o, Interrupter& interrupter)
{
    return openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(
        interrupter, xform, mesh.points, mesh.triangles, mesh.quads, float(o.halfWidthVoxels));
}

// An open surface has no inside, so the signed conversion guesses signs wrongly. The unsigned distance
// rebuilt at a small positive iso value is a closed shell of thickness 2 * offset around it.
openvdb::FloatGrid::Ptr openMeshToShell(const Mesh& mesh, const openvdb::math::Transform& xform,
                                        const ScanOptions& o, Interrupter& interrupter)
{
    const float band = float(o.halfWidthVoxels + o.shellOffsetVoxels + 1.0);
    auto unsignedField = openvdb::tools::meshToUnsignedDistanceField<openvdb::FloatGrid>(
        interrupter, xform, mesh.points, mesh.triangles, mesh.quads, band);
    throwIfCanceled(&interrupter);
    const float iso = float(o.shellOffsetVoxels * o.voxelSize);
    return openvdb::tools::levelSetRebuild(*unsignedField, iso, float(o.halfWidthVoxels),
                                           float(o.halfWidthVoxels), &xform, &interrupter);
}

openvdb::FloatGrid::Ptr convertOne(const Mesh& mesh, const openvdb::math::Transform& xform,
                                   const ScanOptions& o, Interrupter& interrupter)
{
    const MeshTopology topology = analyzeTopology(mesh);
    openvdb::FloatGrid::Ptr grid;
    if (topology.closed()) {
        grid = closedMeshToLevelSet(mesh, xform, o, interrupter);
    } else if (o.openMeshes == OpenMeshPolicy::Refuse) {
        throw InvalidInput("mesh '" + mesh.name + "' is not closed (" +
            std::to_string(topology.boundaryEdges) + " boundary and " +
            std::to_string(topology.nonManifoldEdges) + " non-manifold edges); close its holes, or let "
            "open meshes be given thickness");
    } else if (const auto solid = o.openMeshes == OpenMeshPolicy::Solidify ?
                   solidify(mesh, o.solidifyVoxels * o.voxelSize) : std::nullopt) {
        grid = closedMeshToLevelSet(*solid, xform, o, interrupter);
    } else {
        grid = openMeshToShell(mesh, xform, o, interrupter);
    }
    throwIfCanceled(&interrupter);
    // No voxel inside: the mesh is degenerate or too thin to be seen at this voxel size.
    if (!grid || grid->tree().activeVoxelCount() == 0 || openvdb::tools::minMax(grid->tree()).min() >= 0.0f) {
        throw InvalidInput("mesh '" + mesh.name + "' produced an empty level set: it is degenerate or "
            "much thinner than a voxel; use a smaller voxel size or give it volume");
    }
    return grid;
}

} // namespace _internal

std::size_t estimateScanBytes(const std::vector<Mesh>& meshes, const ScanOptions& options)
{
    double bytes = 0.0;
    const double bandVoxels = 2.0 * options.halfWidthVoxels + _internal::kLeafPaddingVoxels;
    for (const Mesh& mesh : meshes) {
        const double faceVoxels = surfaceArea(mesh) / (options.voxelSize * options.voxelSize);
        // Area times band thickness is the band of a large surface; a band wider than the object also
        // fills a ball of its half width around it (Steiner's formula), which the area term misses.
        const double ballVoxels = 4.0 / 3.0 * M_PI * std::pow(options.halfWidthVoxels, 3.0);
        bytes += (faceVoxels * bandVoxels + ballVoxels) * _internal::kBytesPerBandVoxel;
    }
    return bytes > double(std::numeric_limits<std::size_t>::max()) ?
        std::numeric_limits<std::size_t>::max() : std::size_t(bytes);
}

openvdb::FloatGrid::Ptr scanConvert(const std::vector<Mesh>& meshes, const ScanOptions& options,
                                    Interrupter* interrupter)
{
    _internal::validateOptions(options);
    if (meshes.empty()) throw InvalidInput("no meshes to convert; select at least one mesh object");
    for (const Mesh& mesh : meshes) {
        validateMesh(mesh);
        _internal::checkExtent(mesh, options.voxelSize);
    }
    const std::size_t estimate = estimateScanBytes(meshes, options);
    if (estimate > options.memoryBudgetBytes) {
        throw ResourceLimit("the level set would need about " + _internal::gib(double(estimate)) +
            ", over the memory budget of " + _internal::gib(double(options.memoryBudgetBytes)) +
            "; use a larger voxel size or raise the budget");
    }

    Interrupter local;
    Interrupter& interrupt = interrupter ? *interrupter : local;
    const auto xform = openvdb::math::Transform::createLinearTransform(options.voxelSize);
    openvdb::FloatGrid::Ptr result;
    for (std::size_t i = 0; i < meshes.size(); ++i) {
        throwIfCanceled(&interrupt, int(100 * i / meshes.size()));
        auto grid = _internal::convertOne(meshes[i], *xform, options, interrupt);
        if (!result) {
            result = grid;
        } else {
            openvdb::tools::csgUnion(*result, *grid);
        }
    }
    result->setName("solid");
    result->setGridClass(openvdb::GRID_LEVEL_SET);
    return result;
}

} // namespace snow
