// Internal: the re-initialization (|grad phi| = 1) of only what a batch of deposits changed, near the new
// zero crossing.
#pragma once

#include "LeafBackup.h"

#include "snow/Interrupter.h"

#include <openvdb/openvdb.h>

#include <cstddef>

namespace snow::_internal {

/// How far from the zero crossing (in voxels) a re-initialization reaches by default: the WENO5
/// stencil's width. Past it a deposit's union already leaves a distance (see MaskedReinitializer).
constexpr double kReinitReachVoxels = 3.0;

/// How a re-initialization steps in pseudo-time: OpenVDB's temporal schemes, each at the CFL number
/// LevelSetTracker gives it.
enum class ReinitStepping
{
    Euler,        ///< TVD_RK1: steps of 0.3 voxels, one gradient evaluation each
    RungeKutta2,  ///< TVD_RK2: steps of 0.9 voxels, two gradient evaluations each
};

/// How a re-initialization takes |grad phi|: OpenVDB's biased gradient schemes.
enum class ReinitScheme
{
    FirstOrder,  ///< FIRST_BIAS: Godunov's upwind differences, 7 values a voxel
    WENO5,       ///< HJWENO5_BIAS: fifth-order WENO, 19 values a voxel (LevelSetTracker's default)
};

/// What one re-initialization does: how many steps, of which kind and with which gradient, on the
/// changed voxels within how many voxels of the zero crossing (infinity: every changed voxel).
struct ReinitOptions
{
    int steps = 3;
    ReinitStepping stepping = ReinitStepping::Euler;
    double reachVoxels = kReinitReachVoxels;
    ReinitScheme scheme = ReinitScheme::WENO5;
};

/// What F_s deposits changed: 3 Euler steps (0.9 voxels of pseudo-time) within the stencil's width. Not
/// one RK2 step, which reaches the same pseudo-time for 2 evaluations instead of 3: with it, the seams
/// between deposits left pits a voxel wide down to the ground, where packages slid back and forth until
/// out of steps (2 packages over 8 seeds of the block-canopy scene in test_roles, none with Euler steps).
/// First-order upwind gradients, not WENO5: a deposit's raise is the union of two distance fields, a
/// distance already but for a seam, which the first-order scheme mends as well: the fidelity table moved
/// by at most 1.3 points of kept snow (the steep plate twice as long: 99.2 -> 97.9%; shelter, flat
/// ground and caps within 0.2 points or a degree), while the small packages' re-initialization on a
/// slab on legs took 0.6-0.7x the time (0.59-0.62 -> 0.34-0.44 s, 5 frames). Draped layers, which lower
/// phi_D up to 4 voxels at once, keep WENO5: with first-order steps for them too, the scour at the foot
/// of a post in wind (test_wind) filled in.
constexpr ReinitOptions kDepositReinit{3, ReinitStepping::Euler, kReinitReachVoxels, ReinitScheme::FirstOrder};

/// What draped layers changed: as far from the crossing as a layer's highest lowering plus the WENO
/// stencil (a layer lowers phi_D by up to kHoldDrapeVoxels at once, and where it ends sideways, at a rim
/// or a steepening, phi_D - t overstates the distance to the rim's new face), for twice the pseudo-time.
/// On a 0.2 m ball on a ground (r = 8 cm, 1 cm voxels, 10 frames) the deposits' 3 voxels and 3 steps
/// left 46,550 pairs of neighbours near the surface a voxel and a half or more apart, and OpenVDB's
/// volume measure 14% over the volume sampled from the grid; 8 voxels and 1.8 voxels of pseudo-time
/// leave 3,907 and 4.6%. That pseudo-time is taken in 2 RK2 steps, not 6 Euler steps: 4 gradient
/// evaluations instead of 6. On that ball with 1 cm of snowfall a frame, the frames' re-initialization
/// took 0.59 s instead of 0.72 s, and OpenVDB's measure came out 5.48% over the volume sampled from the
/// grid (5.43% with Euler steps); test_roles' canopies leave no package stuck with either.
constexpr ReinitOptions kLayerReinit{2, ReinitStepping::RungeKutta2, 8.0};

/// Re-initializes (solves |grad phi| = 1 for) only the voxels a batch of deposits changed, grown by one
/// voxel, that lie within a reach of the zero crossing: OpenVDB's LevelSetTracker::normalize steps,
/// value for value, taken on phi_D's changed leaves in place (see MaskedReinitializer.cc for why not
/// through the tracker).
///
/// Why not the band's whole thickness: a deposit writes min(phi_D, d_shape), the union of two distance
/// fields, which is a distance itself except near the seam where the two cross; and the few
/// pseudo-time steps move values by about a voxel, so far from the surface they changed next to nothing
/// while costing most of the work (the band is r / dx + 2 voxels wide for the collision test).
class MaskedReinitializer
{
public:
    /// For level sets with @a surface's transform and background.
    explicit MaskedReinitializer(const openvdb::FloatGrid& surface, const ReinitOptions& options = kDepositReinit);

    /// Re-initialize the voxels of @a surface in @a changed (which is grown and clipped in place) with
    /// the steps given at construction; returns the number of voxels re-initialized. Throws
    /// Cancelled, with @a surface part-way re-initialized, when @a interrupter was canceled. Each leaf
    /// of @a surface is given to @a backup (if any) before it is first written.
    std::size_t operator()(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed,
                           Interrupter* interrupter = nullptr, LeafBackup* backup = nullptr);

private:
    ReinitOptions mOptions;
    float mReach;  ///< world units
};

/// One MaskedReinitializer call, for a single batch.
std::size_t reinitializeChanged(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed,
                                const ReinitOptions& options = kDepositReinit);

} // namespace snow::_internal
