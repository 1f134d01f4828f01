// Internal: the leaves of a grid as a frame found them, so a frame run on the simulation's own phi_D can
// be taken back (Simulation::runFrame).
#pragma once

#include <openvdb/openvdb.h>

#include <cstddef>
#include <memory>
#include <vector>

namespace snow::_internal {

/// A copy of each leaf of a FloatGrid taken before the first write to it, and of the value there where
/// no leaf was, so that restore() puts every value and active state back as it was when the backup was
/// made. What it keeps follows what a frame writes, not the grid: a frame then runs on phi_D itself
/// instead of on a deep copy of it (a 512^3 frame's phi_D is about 100 MB, all of it copied before).
/// keep() is called before every write; it is not thread-safe (a frame's writes are serial).
class LeafBackup
{
public:
    using LeafT = openvdb::FloatTree::LeafNodeType;

    explicit LeafBackup(openvdb::FloatTree& tree) : mTree(tree), mKept(false), mAcc(mKept) {}
    LeafBackup(const LeafBackup&) = delete;
    LeafBackup& operator=(const LeafBackup&) = delete;

    /// Keep the leaf holding @a ijk as it is now, unless it was kept already.
    void keep(const openvdb::Coord& ijk)
    {
        const openvdb::Coord origin = ijk & ~openvdb::Coord::ValueType(LeafT::DIM - 1);
        if (origin == mLast) return;  // a plan's writes come leaf after leaf
        mLast = origin;
        const openvdb::Coord key(origin[0] >> LeafT::LOG2DIM, origin[1] >> LeafT::LOG2DIM, origin[2] >> LeafT::LOG2DIM);
        if (mAcc.isValueOn(key)) return;
        mAcc.setValueOn(key);
        if (const LeafT* leaf = mTree.probeConstLeaf(origin)) {
            mLeaves.emplace_back(new LeafT(*leaf));
        } else {
            mTiles.push_back({origin, mTree.getValue(origin), mTree.isValueOn(origin)});
        }
    }

    /// Put every kept leaf and tile back (a branch pruned meanwhile is made again); the backup is then
    /// empty.
    void restore()
    {
        for (std::unique_ptr<LeafT>& leaf : mLeaves) mTree.addLeaf(leaf.release());
        for (const Tile& tile : mTiles) mTree.addTile(1, tile.origin, tile.value, tile.active);
        clear();
    }

    /// Forget what was kept (the writes since are the grid's for good).
    void clear()
    {
        mLeaves.clear();
        mTiles.clear();
        mKept.clear();
        mAcc.clear();
        mLast = openvdb::Coord::max();
    }

    /// How many leaves (and tiles) are kept.
    std::size_t size() const { return mLeaves.size() + mTiles.size(); }

private:
    struct Tile
    {
        openvdb::Coord origin;
        float value;
        bool active;
    };
    openvdb::FloatTree& mTree;
    openvdb::MaskTree mKept;  ///< kept leaves, one voxel each at origin / 8
    openvdb::tree::ValueAccessor<openvdb::MaskTree> mAcc;
    openvdb::Coord mLast = openvdb::Coord::max();  ///< the last origin kept or found kept
    std::vector<std::unique_ptr<LeafT>> mLeaves;
    std::vector<Tile> mTiles;
};

} // namespace snow::_internal
