// Internal: the re-initialization (|grad phi| = 1) of only what a batch of deposits changed, near the new
// zero crossing.
#pragma once

#include "snow/Interrupter.h"

#include <openvdb/openvdb.h>

#include <cstddef>

namespace snow::_internal {

/// The re-initialization of what draped layers changed: as far from the crossing as a layer's highest
/// lowering plus the WENO stencil (a layer lowers phi_D by up to kHoldDrapeVoxels at once, and where it
/// ends sideways, at a rim or a steepening, phi_D - t overstates the distance to the rim's new face), in
/// twice the pseudo-time steps. On a 0.2 m ball on a ground (r = 8 cm, 1 cm voxels, 10 frames) the
/// default's 3 voxels and 3 steps left 46,550 pairs of neighbours near the surface a voxel and a half or
/// more apart, and OpenVDB's volume measure 14% over the volume sampled from the grid; 8 and 6 leave
/// 3,907 and 4.6%.
constexpr double kLayerReinitReachVoxels = 8.0;
constexpr int kLayerReinitIterations = 6;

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
