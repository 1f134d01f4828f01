// Internal: moving a package only through free space. Every place a package is put (a closest-point
// projection, a slide step, a nudge off an overhang, a remainder's start) is reached from where it was
// along a path checked against phi, so no package ever passes through a solid or comes out on another
// face of it. (Placing packages by formula - "the lowest boundary point, lifted along the normal" - let
// remainders march through thin walls and land under roofs.)
#pragma once

#include "SurfaceProbe.h"

#include <openvdb/Types.h>

#include <optional>

namespace snow::_internal {

/// How deep (in voxels) a path may dip below phi = 0 and still count as free. Chords between points on
/// a surface dip into it on convex edges (about 0.35 voxel for a one-voxel step round a right angle);
/// the thinnest solid the scan conversion makes, a 2-voxel shell, reads at least 0.5 voxel deep inside.
constexpr double kFreePathDepth = 0.4;

/// Audits moves against phi_S: counts those whose straight path crosses an object, the invariant the
/// guards below keep (FrameStats::crossings). One per task: it holds an accessor.
class PathAudit
{
public:
    /// Off (counts nothing) when @a solid is null.
    PathAudit(const openvdb::FloatGrid* solid, double voxelSize);
    /// Count the move from @a from to @a to if its straight path crosses phi_S.
    void operator()(const openvdb::Vec3d& from, const openvdb::Vec3d& to);
    int crossings() const { return mCrossings; }

private:
    std::optional<SurfaceProbe> mSolid;
    double mDx;
    int mCrossings = 0;
};

/// True when the segment from @a a to @a b stays where phi >= -kFreePathDepth voxels, sampled at most a
/// quarter voxel apart.
bool segmentIsFree(SurfaceProbe& probe, const openvdb::Vec3d& a, const openvdb::Vec3d& b, double voxelSize);

/// From @a point on or inside phi, march along the unit @a direction to the surface (|phi| is a safe
/// step: no surface lies closer), but never into @a solid (phi_S): there the march stops short, since
/// phi_D is negative through an object too and a march at the foot of a wall came out on its far side.
/// Returns the point reached; at most 64 steps.
openvdb::Vec3d marchToSurface(SurfaceProbe& probe, openvdb::Vec3d point, const openvdb::Vec3d& direction,
                              SurfaceProbe& solid, double voxelSize);

/// How far (<= @a distance) a point can move from @a from along the unit @a direction through free
/// space, in quarter-voxel steps.
double freeDistance(SurfaceProbe& probe, const openvdb::Vec3d& from, const openvdb::Vec3d& direction,
                    double distance, double voxelSize);

/// One step of at most a voxel along the surface: @a from (on the surface) moves by @a step within its
/// tangent plane and is projected back onto the surface. Succeeds, updating @a from and @a normal, only
/// when the whole move stays in free space.
bool stepOnSurface(SurfaceProbe& probe, openvdb::Vec3d& from, openvdb::Vec3d& normal, const openvdb::Vec3d& step,
                   double voxelSize);

/// Walk along the surface from @a from, heading along @a heading (projected into each new tangent plane),
/// for up to @a distance in steps of a voxel; stops early where the way is blocked or the surface turns
/// to face downwards. Returns the distance walked; @a from and @a normal are updated, each step audited.
double walkOnSurface(SurfaceProbe& probe, openvdb::Vec3d& from, openvdb::Vec3d& normal, openvdb::Vec3d heading,
                     double distance, double voxelSize, PathAudit& audit);

} // namespace snow::_internal
