// Internal: a coarse signed distance field that answers phi_D's long-range questions (a falling package's
// contact at |phi| <= r, its safe step, the rims of deposit domains a few radii wide) where the fine
// narrow band has only its clamped background to offer.
#pragma once

#include "snow/Interrupter.h"

#include <openvdb/openvdb.h>

#include <memory>

namespace snow::_internal {

/// Half width (voxels) of phi_D's fine narrow band: what the deposits and the draped layer read. A layer
/// lowers voxels up to kHoldDrapeVoxels + kReinitReachVoxels above the zero crossing and reads the
/// gradient a voxel further (its feet's slopes are read at the crossing itself). Questions that read
/// further (up to r, or a deposit domain's rim) go to a CollisionField. At 10 voxels (a voxel to spare
/// and the march of the air past a layer's reach two more), Figure 10's deposits took 1.26 times as
/// long over 4 seeds, its snow the same within their spread.
constexpr double kFineBandVoxels = 8.0;

/// Coarse voxels per fine voxel side at most: the coarse field must still resolve a package (h <= r / 2).
constexpr int kMaxCoarsening = 4;

/// phi_D resampled on a grid kMaxCoarsening (or fewer) times coarser, its band as wide as a package's
/// contact test reads (r plus two coarse voxels): at 4x, 64 times fewer voxels a unit of band than the
/// fine grid would need for the same reach.
///
/// Built from the fine band alone: the coarse voxels whose centres (which are fine voxel centres) lie
/// within the fine band's trusted width take its values exactly; OpenVDB's fast sweeping
/// (tools::dilateSdf) extends them outwards to the coarse band. A frame builds it at its start and again
/// once enough of phi_D has changed (Buildup.cc, kCollisionRefreshShare); between two builds new snow
/// makes it overstate distances by what grew since, which the probe bounds (SurfaceProbe::maxStep): no
/// step can carry a package past the fine band, where the fine values decide.
class CollisionField
{
public:
    /// Whether @a fine, a level set of voxel size @a dx, needs a coarse field for packages of @a radius:
    /// its band is narrower than the contact test's r / dx + 2 voxels.
    static bool neededFor(const openvdb::FloatGrid& fine, double radius);

    /// The coarse voxel size for packages of @a radius on fine voxels of @a dx, and the band (world units)
    /// the contact test reads.
    static double coarseVoxelSize(double radius, double dx);
    static double contactReach(double radius, double dx) { return radius + 2.0 * coarseVoxelSize(radius, dx); }

    /// Peak bytes a build for packages of @a radius takes on a surface of @a area (m^2) seen at voxel size
    /// @a dx: the coarse band over the area, or the ball of its reach round a small object.
    static double estimateBytes(double area, double radius, double dx);

    /// Throws ResourceLimit where a build for @a fine would take more than @a budget bytes.
    static void checkBudget(const openvdb::FloatGrid& fine, double radius, double budget);

    /// The coarse field of @a fine for packages of @a radius (neededFor() must hold).
    static std::shared_ptr<const CollisionField> build(const openvdb::FloatGrid& fine, double radius,
                                                       Interrupter* interrupter = nullptr);

    const openvdb::FloatGrid& grid() const { return *mGrid; }
    /// Fine values with |phi| below this (world units) are the fine band's own; beyond it, the coarse ones.
    double trust() const { return mTrust; }
    /// The longest step (world units) a package may take on a coarse value: less than the fine band's
    /// trusted width, so it cannot pass a surface the coarse field has not seen yet.
    double maxStep() const { return mMaxStep; }

private:
    CollisionField() = default;
    openvdb::FloatGrid::Ptr mGrid;
    double mTrust = 0.0, mMaxStep = 0.0;
};

} // namespace snow::_internal
