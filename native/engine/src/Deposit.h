// Internal: the local level-set raise of one deposit (paper section 4.5 done as a CSG union bounded to
// the package sphere) and the masked re-initialization of what a batch of them changed.
#pragma once

#include "Package.h"

#include "snow/ShapeFunction.h"

#include <openvdb/openvdb.h>

namespace snow::_internal {

/// Union phi_D with the solid under F_s placed at @a site (axis along its normal, bounded by the
/// sphere of radius shape.r about the centre), writing only voxels within the band of the new surface.
/// Marks every written voxel in @a changed and returns the volume really added (m^3), measured on
/// phi_D with a one-voxel smeared Heaviside before and after.
double applyDeposit(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed, const DepositSite& site,
                    const ShapeFunction& shape);

/// Re-initialize (solve |grad phi| = 1 for) only the voxels in @a changed, grown by one voxel, with
/// OpenVDB's LevelSetTracker. Returns the number of voxels in the mask.
std::size_t reinitializeChanged(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed);

} // namespace snow::_internal
