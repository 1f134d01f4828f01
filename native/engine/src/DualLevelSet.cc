#include "snow/DualLevelSet.h"

#include "snow/Error.h"

#include <openvdb/tools/Composite.h>

namespace snow {

DualLevelSet::DualLevelSet(openvdb::FloatGrid::Ptr solid)
    : mSolid(std::move(solid))
{
    if (!mSolid) throw InvalidInput("the dual level set needs a solid grid");
    mSurface = mSolid->deepCopy();
    mSurface->setName("surface");
}

DualLevelSet::DualLevelSet(openvdb::FloatGrid::Ptr solid, openvdb::FloatGrid::Ptr surface)
    : mSolid(std::move(solid)), mSurface(std::move(surface))
{
    if (!mSolid || !mSurface) throw InvalidInput("the dual level set needs both a solid and a surface grid");
    if (mSolid->transform() != mSurface->transform()) {
        throw InvalidInput("solid and surface grids have different transforms; they must share one voxel "
                           "size and origin");
    }
}

openvdb::FloatGrid::Ptr DualLevelSet::snowLayer() const
{
    auto snow = openvdb::tools::csgDifferenceCopy(*mSurface, *mSolid);
    snow->setName("snow");
    snow->setGridClass(openvdb::GRID_LEVEL_SET);
    return snow;
}

} // namespace snow
