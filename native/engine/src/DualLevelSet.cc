#include "snow/DualLevelSet.h"

#include "snow/Error.h"

#include <openvdb/tools/Composite.h>

#include <algorithm>
#include <vector>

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

namespace {

/// Drop the leaves of @a snow that neither hold snow (a voxel inside) nor touch a leaf that does. Where
/// there is no snow the difference is |phi_S| >= 0 over the whole band of the objects: dropping it makes
/// the layer, its file and its meshing (ours or Blender's Volume to Mesh) follow the snow, not the band.
/// The neighbours kept keep the true values beside every surface crossing.
void keepSnowLeaves(openvdb::FloatGrid& snow)
{
    using LeafT = openvdb::FloatTree::LeafNodeType;
    openvdb::MaskTree withSnow(false);
    for (auto leaf = snow.tree().cbeginLeaf(); leaf; ++leaf) {
        const float* values = leaf->buffer().data();
        if (std::any_of(values, values + LeafT::SIZE, [](float v) { return v < 0.0f; })) {
            withSnow.setValueOn(leaf->origin());
        }
    }
    constexpr int dim = int(LeafT::DIM);
    std::vector<openvdb::Coord> drop;
    for (auto leaf = snow.tree().cbeginLeaf(); leaf; ++leaf) {
        const openvdb::Coord o = leaf->origin();
        bool near = false;
        for (int dx = -dim; dx <= dim && !near; dx += dim)
            for (int dy = -dim; dy <= dim && !near; dy += dim)
                for (int dz = -dim; dz <= dim && !near; dz += dim) near = withSnow.isValueOn(o.offsetBy(dx, dy, dz));
        if (!near) drop.push_back(o);
    }
    const float background = snow.background();
    for (const openvdb::Coord& o : drop) snow.tree().addTile(1, o, background, false);
}

} // namespace

openvdb::FloatGrid::Ptr DualLevelSet::snowLayer() const
{
    auto snow = openvdb::tools::csgDifferenceCopy(*mSurface, *mSolid);
    keepSnowLeaves(*snow);
    snow->setName("snow");
    snow->setGridClass(openvdb::GRID_LEVEL_SET);
    return snow;
}

} // namespace snow
