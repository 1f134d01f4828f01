// Where snow may stick on the objects: the faces that hold no snow (Mesh::sticks; a `block` object, a
// face mask) as a voxel mask beside phi_S, read by the tracer where a package lands on a bare surface.
#pragma once

#include "snow/Interrupter.h"
#include "snow/Mesh.h"

#include <openvdb/openvdb.h>

#include <vector>

namespace snow {

/// How far from the faces (voxels) buildNoStickMask() classifies voxels: a landing point within a voxel
/// of a face (sticksAt()) rounds to a voxel centre at most 0.87 voxel further away.
constexpr double kNoStickBandVoxels = 3.0;

/// How close (voxels) phi_S must be at a landing point for it to count as the bare object surface: snow
/// resting on snow deeper than this always sticks.
constexpr double kBareSurfaceVoxels = 1.0;

/// Whether some face of @a meshes holds no snow.
bool anyNonSticking(const std::vector<Mesh>& meshes);

/// The voxels within kNoStickBandVoxels of the meshes' faces whose nearest face, over all meshes, holds
/// no snow: a BoolGrid named "no_stick", active (true) there, with the linear transform of the given
/// voxel size that scanConvert() gives phi_S. Null when every face holds snow (nothing to look up).
/// Ties go to the earlier mesh, so the mask depends on the meshes alone. Throws InvalidInput for a bad
/// voxel size or mesh, Cancelled when @a interrupter was canceled.
openvdb::BoolGrid::Ptr buildNoStickMask(const std::vector<Mesh>& meshes, double voxelSize,
                                        Interrupter* interrupter = nullptr);

/// Whether snow landing at world point @a x may stay there: false only where the nearest voxel is in
/// @a noStick and @a solid (phi_S) reads at most kBareSurfaceVoxels there, i.e. on the bare surface of
/// a face that holds no snow. Thread-safe (no shared accessor).
bool sticksAt(const openvdb::BoolGrid& noStick, const openvdb::FloatGrid& solid, const openvdb::Vec3d& x);

} // namespace snow
