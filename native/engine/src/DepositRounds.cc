#include "DepositRounds.h"

#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>

namespace snow::_internal {

namespace {

/// How far from its site a layer draped for package @a p reads phi_D (DrapedLayer::reads(): its box, 3
/// voxels past the widest domain, and a band's width and 3 voxels more).
double layerReach(const DepositRun& run, const Package& p)
{
    const double dx = run.context.voxelSize;
    return kHoldMaxDomain * p.radius() + (std::ceil(run.surface.background() / dx) + 6.0) * dx;
}

} // namespace

openvdb::CoordBBox expectedRegion(const DepositRun& run, const Package& p, const DepositSite& site, bool layersLikely)
{
    const double dx = run.context.voxelSize;
    double reach = (site.centre - site.surfacePoint).length() + site.radius + run.surface.background() + 2.0 * dx;
    if (p.draped || layersLikely) reach = std::max(reach, layerReach(run, p));
    return voxelsWithin(site.surfacePoint, reach, dx);
}

bool mayPlanBesideOthers(const DepositRun& run, const Package& p, const DepositSite& site)
{
    const openvdb::CoordBBox widest = run.settings.depositDomain == DepositDomain::Hold
        ? voxelsWithin(site.surfacePoint, layerReach(run, p), run.context.voxelSize) : expectedRegion(run, p, site, false);
    return widest.volume() <= kSpeculativeRegionVoxels;
}

std::size_t speculationWidth()
{
    const std::size_t threads = std::min<std::size_t>(
        std::size_t(tbb::this_task_arena::max_concurrency()),
        tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
    return threads <= 1 ? 1 : kSpeculationPerThread * threads;
}

} // namespace snow::_internal
