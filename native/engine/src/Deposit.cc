#include "Deposit.h"

#include <openvdb/tools/LevelSetTracker.h>
#include <openvdb/tools/Morphology.h>

#include <algorithm>
#include <cmath>

namespace snow::_internal {

namespace {

/// Fraction of a voxel inside the surface, for a distance @a phi at its centre.
inline double insideFraction(double phi, double dx) { return std::clamp(0.5 - phi / dx, 0.0, 1.0); }

/// Approximate signed distance to the deposit solid: below the graph of F_s and inside the sphere.
inline double shapeDistance(const openvdb::Vec3d& w, const openvdb::Vec3d& n, const ShapeFunction& f)
{
    const double z = w.dot(n);
    const double d = (w - n * z).length();
    const double slope = f.slope(d);
    const double graph = (z - f(d)) / std::sqrt(1.0 + slope * slope);  // first-order distance to a graph
    const double sphere = w.length() - f.r;
    return std::max(graph, sphere);
}

} // namespace

double applyDeposit(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed, const DepositSite& site,
                    const ShapeFunction& shape)
{
    const double dx = surface.voxelSize()[0];
    const double band = surface.background();
    const double reach = shape.r + band;  // the new surface lies within r; its band within r + band
    const openvdb::Vec3d c = site.centre;
    const openvdb::Coord lo = openvdb::Coord::floor((c - openvdb::Vec3d(reach)) / dx);
    const openvdb::Coord hi = openvdb::Coord::floor((c + openvdb::Vec3d(reach)) / dx) + openvdb::Coord(1);
    auto acc = surface.getAccessor();
    auto mask = changed.getAccessor();
    double added = 0.0;
    openvdb::Coord ijk;
    for (ijk[0] = lo[0]; ijk[0] <= hi[0]; ++ijk[0]) {
        for (ijk[1] = lo[1]; ijk[1] <= hi[1]; ++ijk[1]) {
            for (ijk[2] = lo[2]; ijk[2] <= hi[2]; ++ijk[2]) {
                const openvdb::Vec3d w = ijk.asVec3d() * dx - c;
                if (w.lengthSqr() > reach * reach) continue;
                const double phi = shapeDistance(w, site.normal, shape);
                const float old = acc.getValue(ijk);
                if (phi >= double(old)) continue;
                const float updated = float(std::max(phi, -double(band)));
                added += insideFraction(updated, dx) - insideFraction(old, dx);
                acc.setValue(ijk, updated);
                mask.setValueOn(ijk);
            }
        }
    }
    return added * dx * dx * dx;
}

std::size_t reinitializeChanged(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed)
{
    if (changed.tree().empty()) return 0;
    // Upwind differences of the changed voxels' neighbours change too.
    openvdb::tools::dilateActiveValues(changed.tree(), 1, openvdb::tools::NN_FACE,
                                       openvdb::tools::IGNORE_TILES);
    changed.tree().topologyIntersection(surface.tree());
    const std::size_t voxels = changed.tree().activeVoxelCount();
    openvdb::tools::LevelSetTracker<openvdb::FloatGrid> tracker(surface);
    tracker.setNormCount(3);
    tracker.normalize(&changed.tree());
    return voxels;
}

} // namespace snow::_internal
