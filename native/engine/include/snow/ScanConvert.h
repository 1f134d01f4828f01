// Scan conversion of scene meshes into one narrow-band level set (the static solid phi_S).
#pragma once

#include "snow/Interrupter.h"
#include "snow/Mesh.h"

#include <openvdb/openvdb.h>

#include <cstddef>
#include <vector>

namespace snow {

/// What to do with a mesh that has holes or non-manifold edges, for which a plain signed conversion
/// would return wrong inside/outside signs.
enum class OpenMeshPolicy {
    /// Give it thickness behind its faces (snow::solidify), so a ground plane's surface stays where the
    /// snow rests; a sheet whose faces cannot be oriented consistently is wrapped in a shell instead.
    Solidify,
    /// Wrap it in a closed shell: the unsigned distance field rebuilt at a small iso offset. A thin open
    /// sheet (a single ground plane) becomes a slab 2 * offset thick.
    CloseShell,
    /// Refuse with an InvalidInput error naming the mesh.
    Refuse,
};

/// Settings of scanConvert().
struct ScanOptions
{
    double voxelSize = 0.05;            ///< metres; must be > 0
    double halfWidthVoxels = 3.0;       ///< narrow-band half width, in voxels; >= 2
    OpenMeshPolicy openMeshes = OpenMeshPolicy::Solidify;
    double solidifyVoxels = 3.0;        ///< thickness given to an open sheet by Solidify, in voxels; > 0
    double shellOffsetVoxels = 1.0;     ///< iso offset of a closed shell, in voxels; > 0
    std::size_t memoryBudgetBytes = std::size_t(8) << 30;  ///< refuse grids estimated above this
};

/// Conservative estimate of the peak bytes the conversion of these meshes needs (the result grid plus
/// OpenVDB's intermediate index grid), from surface area and band width.
std::size_t estimateScanBytes(const std::vector<Mesh>& meshes, const ScanOptions& options);

/// Convert every mesh to a level set and union them into one grid of class GRID_LEVEL_SET named
/// "solid", with a linear transform of the given voxel size (standard OpenVDB cell-centred convention).
/// Throws InvalidInput for bad meshes or options, ResourceLimit when estimateScanBytes() exceeds the
/// budget, Cancelled when @a interrupter was canceled.
openvdb::FloatGrid::Ptr scanConvert(const std::vector<Mesh>& meshes, const ScanOptions& options,
                                    Interrupter* interrupter = nullptr);

} // namespace snow
