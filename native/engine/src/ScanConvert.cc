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

// Forwards OpenVDB's per-call progress (0..100 for each meshToVolume or levelSetRebuild) into one span
// [lo, hi] of the whole conversion's percentage, so that what the caller reads only ever grows while the
// meshes are converted one after another; canceling is the parent's.
class SpanInterrupter : public openvdb::util::NullInterrupter
{
public:
    SpanInterrupter(Interrupter& parent, double lo, double hi) : mParent(parent), mLo(lo), mHi(hi) {}

    bool wasInterrupted(int percent = -1) override
    {
        if (percent < 0) return mParent.wasInterrupted();
        const double within = std::clamp(percent, 0, 100) / 100.0;
        // Never below what was already reported: a mesh's second tool starts again at 0.
        const int overall = std::max(mParent.percent(), int(mLo + (mHi - mLo) * within));
        return mParent.wasInterrupted(overall);
    }
    /// The same span split in two: the first / second half, for a conversion made of two tools.
    SpanInterrupter firstHalf() const { return SpanInterrupter(mParent, mLo, 0.5 * (mLo + mHi)); }
    SpanInterrupter secondHalf() const { return SpanInterrupter(mParent, 0.5 * (mLo + mHi), mHi); }

private:
    Interrupter& mParent;
    double mLo, mHi;
};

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
                                             const ScanOptions& o, SpanInterrupter& interrupter)
{
    return openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(
        interrupter, xform, mesh.points, mesh.triangles, mesh.quads, float(o.halfWidthVoxels));
}

// An open surface has no inside, so the signed conversion guesses signs wrongly. The unsigned distance
// rebuilt at a small positive iso value is a closed shell of thickness 2 * offset around it.
openvdb::FloatGrid::Ptr openMeshToShell(const Mesh& mesh, const openvdb::math::Transform& xform,
                                        const ScanOptions& o, SpanInterrupter& interrupter, Interrupter& cancel)
{
    const float band = float(o.halfWidthVoxels + o.shellOffsetVoxels + 1.0);
    SpanInterrupter field = interrupter.firstHalf(), rebuild = interrupter.secondHalf();
    auto unsignedField = openvdb::tools::meshToUnsignedDistanceField<openvdb::FloatGrid>(
        field, xform, mesh.points, mesh.triangles, mesh.quads, band);
    throwIfCanceled(&cancel);
    const float iso = float(o.shellOffsetVoxels * o.voxelSize);
    return openvdb::tools::levelSetRebuild(*unsignedField, iso, float(o.halfWidthVoxels),
                                           float(o.halfWidthVoxels), &xform, &rebuild);
}

openvdb::FloatGrid::Ptr convertOne(const Mesh& mesh, const openvdb::math::Transform& xform,
                                   const ScanOptions& o, SpanInterrupter& progress, Interrupter& interrupter)
{
    const MeshTopology topology = analyzeTopology(mesh);
    openvdb::FloatGrid::Ptr grid;
    if (topology.closed()) {
        grid = closedMeshToLevelSet(mesh, xform, o, progress);
    } else if (o.openMeshes == OpenMeshPolicy::Refuse) {
        throw InvalidInput("mesh '" + mesh.name + "' is not closed (" +
            std::to_string(topology.boundaryEdges) + " boundary and " +
            std::to_string(topology.nonManifoldEdges) + " non-manifold edges); close its holes, or let "
            "open meshes be given thickness");
    } else if (const auto solid = o.openMeshes == OpenMeshPolicy::Solidify ?
                   solidify(mesh, o.solidifyVoxels * o.voxelSize) : std::nullopt) {
        grid = closedMeshToLevelSet(*solid, xform, o, progress);
    } else {
        grid = openMeshToShell(mesh, xform, o, progress, interrupter);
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

namespace _internal {

double estimateMeshBytes(const Mesh& mesh, const ScanOptions& options)
{
    const double bandVoxels = 2.0 * options.halfWidthVoxels + kLeafPaddingVoxels;
    const double faceVoxels = surfaceArea(mesh) / (options.voxelSize * options.voxelSize);
    // Area times band thickness is the band of a large surface; a band wider than the object also
    // fills a ball of its half width around it (Steiner's formula), which the area term misses.
    const double ballVoxels = 4.0 / 3.0 * M_PI * std::pow(options.halfWidthVoxels, 3.0);
    return (faceVoxels * bandVoxels + ballVoxels) * kBytesPerBandVoxel;
}

} // namespace _internal

std::size_t estimateScanBytes(const std::vector<Mesh>& meshes, const ScanOptions& options)
{
    double bytes = 0.0;
    for (const Mesh& mesh : meshes) bytes += _internal::estimateMeshBytes(mesh, options);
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
    // Each mesh gets a share of the percentage as large as its share of the band (its estimated bytes),
    // so the progress moves about evenly in time; the unions take the last few percent.
    std::vector<double> share(meshes.size());
    double total = 0.0;
    for (std::size_t i = 0; i < meshes.size(); ++i) total += share[i] = _internal::estimateMeshBytes(meshes[i], options);
    const double span = meshes.size() > 1 ? 95.0 : 100.0;
    double done = 0.0;
    openvdb::FloatGrid::Ptr result;
    for (std::size_t i = 0; i < meshes.size(); ++i) {
        const double lo = span * done / total, hi = span * (done += share[i]) / total;
        throwIfCanceled(&interrupt, int(lo));
        _internal::SpanInterrupter progress(interrupt, lo, hi);
        auto grid = _internal::convertOne(meshes[i], *xform, options, progress, interrupt);
        if (!result) {
            result = grid;
        } else {
            // The union of large grids takes a while and cannot be interrupted: not started once canceled.
            throwIfCanceled(&interrupt);
            openvdb::tools::csgUnion(*result, *grid);
        }
    }
    throwIfCanceled(&interrupt, 100);
    result->setName("solid");
    result->setGridClass(openvdb::GRID_LEVEL_SET);
    return result;
}

} // namespace snow
