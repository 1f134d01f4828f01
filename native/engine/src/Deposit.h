// Internal: the local level-set raise of one deposit (paper section 4.5 done as a CSG union bounded to
// the package sphere) and the masked re-initialization of what a batch of them changed.
#pragma once

#include "Package.h"

#include "snow/Interrupter.h"
#include "snow/ShapeFunction.h"

#include <openvdb/openvdb.h>

#include <utility>
#include <vector>

namespace snow::_internal {

/// One deposit: F_s about the axis through @a centre along @a normal, bounded by the sphere of radius
/// profile.r about the centre and, below, by the plane at depth @a floor under the tangent plane, so a
/// raise never leaves a ball of snow hanging off an edge (the paper propagates the existing surface
/// outwards, which does not either).
struct DepositShape
{
    openvdb::Vec3d centre;
    openvdb::Vec3d normal;
    ShapeFunction profile;
    double floor = 0.0;
};

/// The volume (m^3) that applyDeposit() would add, without changing anything.
double measureDeposit(const openvdb::FloatGrid& surface, const DepositShape& shape);

/// What one deposit changes: the voxels it lowers with their new values, and the volume that adds.
struct DepositPlan
{
    std::vector<std::pair<openvdb::Coord, float>> writes;
    double added = 0.0;  ///< m^3, measured on phi_D with a one-voxel smeared Heaviside before and after
};

/// Plan the union of phi_D with the deposit solid, writing only voxels within the band of the new
/// surface. Reads only, so deposits far apart are planned in parallel.
DepositPlan planDeposit(const openvdb::FloatGrid& surface, const DepositShape& shape);

/// Write a plan into phi_D, marking every written voxel in @a changed.
void applyPlan(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed, const DepositPlan& plan);

/// planDeposit() then applyPlan(); returns the volume really added (m^3).
double applyDeposit(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed, const DepositShape& shape);

/// How far from the zero crossing (in voxels) a re-initialization reaches by default: the WENO5
/// stencil's width. Past it a deposit's union already leaves a distance (see MaskedReinitializer).
constexpr double kReinitReachVoxels = 3.0;

/// Re-initializes (solves |grad phi| = 1 for) only the voxels a batch of deposits changed, grown by one
/// voxel, that lie within a reach of the zero crossing. Keeps its scratch grid from call to call: a
/// fresh grid's upper tree nodes are large zeroed tables, and allocating them for every buffer of
/// deposits cost about a quarter of the work.
///
/// Why not the band's whole thickness: a deposit writes min(phi_D, d_shape), the union of two distance
/// fields, which is a distance itself except near the seam where the two cross; and the few
/// pseudo-time steps move values by about a voxel, so far from the surface they changed next to nothing
/// while costing most of the work (the band is r / dx + 2 voxels wide for the collision test).
class MaskedReinitializer
{
public:
    /// For level sets with @a surface's transform and background; @a reachVoxels bounds the
    /// re-initialized voxels to |phi| <= reachVoxels * dx (infinity: every changed voxel).
    explicit MaskedReinitializer(const openvdb::FloatGrid& surface, int iterations = 3,
                                 double reachVoxels = kReinitReachVoxels);

    /// Re-initialize the voxels of @a surface in @a changed (which is grown and clipped in place) with
    /// the pseudo-time steps given at construction; returns the number of voxels re-initialized. Throws
    /// Cancelled, with @a surface part-way re-initialized, when @a interrupter was canceled.
    std::size_t operator()(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed,
                           Interrupter* interrupter = nullptr);

private:
    openvdb::FloatGrid::Ptr mLocal;
    int mIterations;
    float mReach;  ///< world units
};

/// One MaskedReinitializer call, for a single batch.
std::size_t reinitializeChanged(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed, int iterations = 3);

} // namespace snow::_internal
