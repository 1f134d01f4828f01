#include "CollisionField.h"

#include "snow/Error.h"

#include <openvdb/tools/FastSweeping.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <openvdb/tree/LeafManager.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

namespace snow::_internal {

namespace {

/// The contact test's reach in fine voxels: r / dx + 2 (Simulation::requiredHalfWidth's wide band).
double contactBandVoxels(double radius, double dx) { return std::ceil(radius / dx) + 2.0; }

/// The coarse voxels whose centres lie within @a trust of @a fine's zero crossing, with fine's values
/// there (a coarse centre I * h is the fine centre k * I); their signs flood the rest of the tree.
openvdb::FloatGrid::Ptr seedsOf(const openvdb::FloatGrid& fine, int k, double trust, float background)
{
    using Leaf = openvdb::FloatTree::LeafNodeType;
    using Seed = std::pair<openvdb::Coord, float>;
    openvdb::tree::LeafManager<const openvdb::FloatTree> leaves(fine.tree());
    std::vector<std::vector<Seed>> found(leaves.leafCount());
    leaves.foreach([&](const Leaf& leaf, std::size_t n) {
        for (auto it = leaf.cbeginValueOn(); it; ++it) {
            const openvdb::Coord ijk = it.getCoord();
            if (ijk[0] % k || ijk[1] % k || ijk[2] % k || !(std::abs(*it) < trust)) continue;
            found[n].emplace_back(openvdb::Coord(ijk[0] / k, ijk[1] / k, ijk[2] / k), *it);
        }
    });
    auto seeds = openvdb::FloatGrid::create(background);
    auto acc = seeds->getAccessor();
    for (const auto& leafSeeds : found) {
        for (const auto& [ijk, value] : leafSeeds) acc.setValue(ijk, value);
    }
    openvdb::tools::signedFloodFill(seeds->tree());
    return seeds;
}

} // namespace

double CollisionField::coarseVoxelSize(double radius, double dx)
{
    // Coarse voxels that still resolve the package (h <= r / 2), so its contact reads a field that has
    // its shape; exact multiples of dx, so the seeds are the fine voxels' own values.
    return std::clamp(int(std::floor(radius / (2.0 * dx))), 1, kMaxCoarsening) * dx;
}

double CollisionField::estimateBytes(double area, double radius, double dx)
{
    const double h = coarseVoxelSize(radius, dx), reach = contactReach(radius, dx) / h + 1.0;
    // The grid, the sweep's copy of it and its mask, and the slices it sweeps by: 32 bytes a voxel.
    constexpr double kBytesPerVoxel = 32.0;
    return (area / (h * h) * 2.0 * reach + 4.0 / 3.0 * M_PI * reach * reach * reach) * kBytesPerVoxel;
}

void CollisionField::checkBudget(const openvdb::FloatGrid& fine, double radius, double budget)
{
    if (!neededFor(fine, radius)) return;
    const double dx = fine.voxelSize()[0];
    // The band's voxels over its thickness give the surface's area.
    const double area = double(fine.activeVoxelCount()) * dx * dx / (2.0 * double(fine.background()) / dx);
    const double bytes = estimateBytes(area, radius, dx);
    if (bytes <= budget) return;
    char text[256];
    std::snprintf(text, sizeof text, "the collision field for packages of radius %g m would take about %.1f GiB, "
                  "over the memory budget of %.1f GiB; use a smaller package radius", radius,
                  bytes / double(1u << 30), budget / double(1u << 30));
    throw ResourceLimit(text);
}

bool CollisionField::neededFor(const openvdb::FloatGrid& fine, double radius)
{
    const double dx = fine.voxelSize()[0];
    // The background is a float: the wide band can read a few millionths of a voxel short.
    return double(fine.background()) / dx + 1e-3 < contactBandVoxels(radius, dx);
}

std::shared_ptr<const CollisionField> CollisionField::build(const openvdb::FloatGrid& fine, double radius,
                                                            Interrupter* interrupter)
{
    const double dx = fine.voxelSize()[0];
    const double band = double(fine.background());
    if (band < 3.0 * dx) throw InvalidInput("phi_D's narrow band is under 3 voxels: re-scan-convert it");
    const double h = coarseVoxelSize(radius, dx);
    const int k = int(std::lround(h / dx));
    auto field = std::shared_ptr<CollisionField>(new CollisionField());
    // A stencil reading |phi| below band - dx has no clamped corner: the fine value is a distance there.
    field->mTrust = band - dx;
    field->mMaxStep = field->mTrust - 0.5 * dx;
    const double reach = contactReach(radius, dx);
    const int dilation = std::max(1, int(std::ceil((reach - field->mTrust) / h)) + 1);
    auto seeds = seedsOf(fine, k, field->mTrust, float(field->mTrust + h));
    seeds->setTransform(openvdb::math::Transform::createLinearTransform(h));
    seeds->setGridClass(openvdb::GRID_LEVEL_SET);
    throwIfCanceled(interrupter);
    if (seeds->tree().activeVoxelCount() == 0) {
        throw InvalidInput("phi_D has no voxel within its narrow band of the surface; the collision field "
                           "needs one (is the grid empty?)");
    }
    field->mGrid = openvdb::tools::dilateSdf(*seeds, dilation, openvdb::tools::NN_FACE_EDGE_VERTEX);
    field->mGrid->setName("collision");
    return field;
}

} // namespace snow::_internal
