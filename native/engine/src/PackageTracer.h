// Internal: tracing one snow package against a frozen phi_D until it reaches a stable deposit site or
// is lost (paper sections 4.2-4.4). Pure reads: many tracers run in parallel on one grid.
#pragma once

#include "Package.h"
#include "SurfacePath.h"
#include "SurfaceProbe.h"

#include <limits>

#include "snow/Buildup.h"
#include "snow/StickMask.h"
#include "snow/WindField.h"

namespace snow::_internal {

/// Where packages live: leaving the box sideways or falling below its floor loses them.
struct Domain
{
    openvdb::Vec3d lo, hi;  ///< hi.z() is unused: snow may grow without bound
    bool contains(const openvdb::Vec3d& p) const
    {
        return p.x() >= lo.x() && p.x() <= hi.x() && p.y() >= lo.y() && p.y() <= hi.y() && p.z() >= lo.z();
    }
};

/// Everything a trace reads; shared, read-only.
struct TraceContext
{
    const openvdb::FloatGrid* surface = nullptr;
    /// Where surface's narrow band is narrower than the contact test reads: the coarse distances past
    /// it (SurfaceProbe); null: the band reads them itself.
    const CollisionField* coarse = nullptr;
    const BuildupSettings* settings = nullptr;
    Domain domain;
    double angleOfRepose = 0.0;  ///< degrees
    double voxelSize = 0.0;
    const WindField* wind = nullptr;  ///< null: still air
    /// phi_S: guards a buried package's way out and audits that no move crosses an object
    /// (TraceOutcome::crossings); null: neither.
    const openvdb::FloatGrid* solid = nullptr;
    /// The voxels by faces that hold no snow (StickMask.h); null: snow may stick everywhere.
    const openvdb::BoolGrid* noStick = nullptr;
};

/// Whether a package at the stable surface point @a x may deposit there: not on the bare surface of a
/// face that holds no snow, where it slides on as on a slope steeper than the limit.
inline bool landingSticks(const TraceContext& c, const openvdb::Vec3d& x)
{
    return !c.noStick || !c.solid || sticksAt(*c.noStick, *c.solid, x);
}

/// Follow a wind package until it touches phi_D (|phi| <= r, true) or leaves the domain or runs out
/// of steps (false); @a velocity is its velocity, updated in place.
bool fallUntilContact(Package& package, openvdb::Vec3d& velocity, const TraceContext& context,
                      SurfaceProbe& probe, Random& random, PathAudit* audit = nullptr);

/// Trace @a package (position, volume and step count are updated in place). Every move is checked to
/// stay in free space (SurfacePath.h); a package that cannot move on without crossing a solid ends
/// Blocked.
TraceOutcome tracePackage(Package& package, const TraceContext& context, SurfaceProbe& probe);

/// Section 4.4: from a stable surface point, move the centre inwards along -n by the largest phi on the
/// circle where the tangent plane meets the package sphere, until that circle is inside phi_D.
/// Returns false when the test fails (the package then moves on).
bool findDepositSite(const openvdb::Vec3d& surfacePoint, const openvdb::Vec3d& normal, double radius,
                     double voxelSize, SurfaceProbe& probe, Random& random, DepositSite& site);

/// findDepositSite() for DepositDomain::Hold: where the centre moved in by no more than kHoldRest voxels
/// (the sagitta of a curved surface, a faint bump) the deposit rests on the surface instead, its floor
/// just reaching the rim: moving in there swallowed the low deposits near the limit slope, and caps
/// ended 15 degrees short of it.
bool findHoldSite(const openvdb::Vec3d& surfacePoint, const openvdb::Vec3d& normal, double radius,
                  double voxelSize, SurfaceProbe& probe, Random& random, DepositSite& site);

/// The unit direction, in the tangent plane of @a axis, towards the lowest part of the surface round
/// the circle of @a radius about @a x; zero where it all lies within a quarter voxel of the plane. The
/// circle is sampled from a random angle on, so ties (level ground, a straight edge) favour no
/// direction: from a fixed start, still air drifted snow towards +X (Figure 12's buildings had 15% less
/// on their -X sides).
openvdb::Vec3d dropDirection(const openvdb::Vec3d& x, const openvdb::Vec3d& axis, double radius,
                             double voxelSize, SurfaceProbe& probe, Random& random);

/// What lies straight below a point: the object (phi_S) at @a depth, its slope there in degrees from
/// level; depth is infinite (and slope NaN) when no object lies within the reach asked for.
struct Support
{
    double depth = std::numeric_limits<double>::infinity();
    double slope = std::numeric_limits<double>::quiet_NaN();
};

/// The object straight below @a x, found by stepping down through phi_S (steps of phi, so a few per
/// narrow band), within @a reach.
Support supportBelow(openvdb::Vec3d x, double reach, double voxelSize, SurfaceProbe& solid);

/// The horizontal unit direction from @a x towards an edge of the object that holds the snow there:
/// the mean of the directions (16, from a random start) in which, @a radius away, no object lies
/// within two radii below the one under @a x; zero where there is none (on ground, on a sphere's cap).
/// It looks at the objects, not at the snow: the snow's own shape (the shoulder where it rounds off at
/// a plate's edge, the flank of a mound) does not count, so going away from an edge never climbs a
/// mound. (Looking at phi_D instead, remainders piled up into 30 cm mounds on a level plate under 12 cm
/// of snow.)
openvdb::Vec3d objectEdgeDirection(const openvdb::Vec3d& x, double radius, double voxelSize,
                                   SurfaceProbe& solid, Random& random);

} // namespace snow::_internal
