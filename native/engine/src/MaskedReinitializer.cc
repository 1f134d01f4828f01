#include "MaskedReinitializer.h"

#include "FaceDilation.h"

#include <openvdb/tools/LevelSetTracker.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace snow::_internal {

namespace {

/// Origins of the leaves holding @a changed's voxels and every voxel within @a reach of them (the
/// WENO stencil's), found leaf by leaf: a neighbour leaf is needed only on the sides where active voxels
/// lie within @a reach of the leaf's face.
std::vector<openvdb::Coord> haloLeaves(const openvdb::MaskTree& changed, int reach)
{
    constexpr int dim = int(openvdb::MaskTree::LeafNodeType::DIM);
    std::vector<openvdb::Coord> origins;
    for (auto leaf = changed.cbeginLeaf(); leaf; ++leaf) {
        openvdb::CoordBBox active;  // empty; expanded to the leaf's active voxels
        leaf->evalActiveBoundingBox(active, true);
        if (active.empty()) continue;
        const openvdb::Coord o = leaf->origin();
        int lo[3], hi[3];
        for (int a = 0; a < 3; ++a) {
            lo[a] = active.min()[a] - o[a] < reach ? -1 : 0;
            hi[a] = o[a] + dim - 1 - active.max()[a] < reach ? 1 : 0;
        }
        for (int i = lo[0]; i <= hi[0]; ++i)
            for (int j = lo[1]; j <= hi[1]; ++j)
                for (int k = lo[2]; k <= hi[2]; ++k) origins.push_back(o.offsetBy(i * dim, j * dim, k * dim));
    }
    std::sort(origins.begin(), origins.end());
    origins.erase(std::unique(origins.begin(), origins.end()), origins.end());
    return origins;
}

/// Switch off the voxels of @a mask where |phi| > @a reach, leaf by leaf in parallel (values only; the
/// topology stays, so no two tasks touch one node).
void keepNearZeroCrossing(openvdb::MaskTree& mask, const openvdb::FloatTree& phi, float reach)
{
    if (!(reach < std::numeric_limits<float>::max())) return;
    openvdb::tree::LeafManager<openvdb::MaskTree> leaves(mask);
    leaves.foreach([&](openvdb::MaskTree::LeafNodeType& leaf, std::size_t) {
        const openvdb::FloatTree::LeafNodeType* values = phi.probeConstLeaf(leaf.origin());
        if (!values) {
            leaf.setValuesOff();
            return;
        }
        for (openvdb::Index i = 0; i < openvdb::MaskTree::LeafNodeType::SIZE; ++i) {
            if (leaf.isValueOn(i) && std::abs(values->getValue(i)) > reach) leaf.setValueOff(i);
        }
    });
    openvdb::tools::pruneInactive(mask);
}

} // namespace

MaskedReinitializer::MaskedReinitializer(const openvdb::FloatGrid& surface, const ReinitOptions& options)
    : mLocal(openvdb::FloatGrid::create(surface.background())), mOptions(options),
      mReach(float(std::min(options.reachVoxels * surface.voxelSize()[0], double(std::numeric_limits<float>::max()))))
{
    mLocal->setTransform(surface.transform().copy());
    mLocal->setGridClass(openvdb::GRID_LEVEL_SET);
}

std::size_t MaskedReinitializer::operator()(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed,
                                            Interrupter* interrupter, LeafBackup* backup)
{
    using LeafT = openvdb::FloatTree::LeafNodeType;
    if (changed.tree().empty()) return 0;
    // Upwind differences of the changed voxels' neighbours change too.
    dilateFacesOnce(changed.tree());
    changed.tree().topologyIntersection(surface.tree());
    keepNearZeroCrossing(changed.tree(), surface.tree(), mReach);
    const std::size_t voxels = changed.tree().activeVoxelCount();

    // LevelSetTracker::normalize(mask) walks and double-buffers every leaf of the grid it is given, on
    // every call. So it is given a grid holding only the changed leaves plus a halo for its WENO stencil
    // (3 voxels); the cost then follows the changed region, not the whole band. The last call's leaves
    // go; its upper nodes and tiles stay (a tile is read only where this call sets it again).
    std::vector<LeafT*> stale;
    mLocal->tree().stealNodes(stale, surface.background(), false);
    for (LeafT* leaf : stale) delete leaf;
    const std::vector<openvdb::Coord> origins = haloLeaves(changed.tree(), 3);
    // Leaves are copied in parallel, then linked in serially (tree topology is not thread-safe).
    std::vector<LeafT*> copies(origins.size(), nullptr);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, origins.size(), 16), [&](const tbb::blocked_range<std::size_t>& r) {
        const auto acc = surface.getConstAccessor();
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            if (const LeafT* source = acc.probeConstLeaf(origins[i])) copies[i] = new LeafT(*source);
        }
    });
    auto& local = mLocal->tree();
    for (std::size_t i = 0; i < origins.size(); ++i) {
        if (copies[i]) {
            local.addLeaf(copies[i]);
        } else {  // inside or outside a tile: keep its sign for the stencil
            local.addTile(1, origins[i], surface.tree().getValue(origins[i]), false);
        }
    }
    openvdb::tools::LevelSetTracker<openvdb::FloatGrid, openvdb::util::NullInterrupter> tracker(*mLocal,
                                                                                              interrupter);
    tracker.setTemporalScheme(mOptions.stepping == ReinitStepping::RungeKutta2 ? openvdb::math::TVD_RK2
                                                                              : openvdb::math::TVD_RK1);
    tracker.setNormCount(mOptions.steps);
    tracker.setSpatialScheme(mOptions.scheme == ReinitScheme::FirstOrder ? openvdb::math::FIRST_BIAS
                                                                        : openvdb::math::HJWENO5_BIAS);
    tracker.normalize(&changed.tree());
    throwIfCanceled(interrupter);

    // Back into phi_D, in parallel: each changed leaf is written by one task, and no leaf is added.
    openvdb::tree::LeafManager<const openvdb::MaskTree> changedLeaves(changed.tree());
    if (backup) {  // serially: the backup is not thread-safe (the deposits kept most of these already)
        for (std::size_t i = 0; i < changedLeaves.leafCount(); ++i) backup->keep(changedLeaves.leaf(i).origin());
    }
    changedLeaves.foreach([&](const openvdb::MaskTree::LeafNodeType& leaf, std::size_t) {
        LeafT* target = surface.tree().probeLeaf(leaf.origin());
        const LeafT* source = local.probeConstLeaf(leaf.origin());
        if (!target || !source) return;
        for (auto it = leaf.cbeginValueOn(); it; ++it) target->setValueOnly(it.pos(), source->getValue(it.pos()));
    });
    return voxels;
}

std::size_t reinitializeChanged(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed, const ReinitOptions& options)
{
    return MaskedReinitializer(surface, options)(surface, changed);
}

} // namespace snow::_internal
