#include "snow/Measure.h"

#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetMeasure.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

namespace snow {

double levelSetVolume(const openvdb::FloatGrid& grid)
{
    return openvdb::tools::levelSetVolume(grid, /*useWorldSpace=*/true);
}

double levelSetArea(const openvdb::FloatGrid& grid)
{
    return openvdb::tools::levelSetArea(grid, /*useWorldSpace=*/true);
}

void sampleWorld(const openvdb::FloatGrid& grid, const openvdb::Vec3d* points, std::size_t count,
                 float* values)
{
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, count, 1024),
        [&](const tbb::blocked_range<std::size_t>& range) {
            // Accessors cache tree paths and are not thread-safe: one per task.
            auto accessor = grid.getConstAccessor();
            openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler>
                sampler(accessor, grid.transform());
            for (std::size_t i = range.begin(); i != range.end(); ++i) {
                values[i] = sampler.wsSample(points[i]);
            }
        });
}

} // namespace snow
