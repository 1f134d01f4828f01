// Internal: a plan's writes into phi_D (Deposit.h's applyPlan), voxel by voxel for a deposit's, leaf by
// leaf and side by side for a draped layer's.
#include "Deposit.h"

#include "LeafBackup.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cstdint>
#include <vector>

namespace snow::_internal {

namespace {

/// A plan's writes by the leaf they fall in: each leaf's writes in the plan's order, the leaves in the
/// order the plan first writes them.
struct WritesByLeaf
{
    struct Leaf
    {
        openvdb::Coord origin;
        std::uint32_t begin = 0, count = 0;  ///< into order
    };
    std::vector<Leaf> leaves;
    std::vector<std::uint32_t> order;  ///< the writes' indices, leaf by leaf

    explicit WritesByLeaf(const std::vector<std::pair<openvdb::Coord, float>>& writes)
    {
        // Leaves found by an open-addressed table on their origins (a layer's writes come neighbour after
        // neighbour across a few hundred leaves); grown as it fills. (treeOrder() would bring each
        // leaf's writes together too, but sorting a layer's 31,000 writes takes longer than writing
        // them.)
        std::vector<std::uint32_t> slot(1024, kEmpty);
        auto hash = [](const openvdb::Coord& o) {
            const std::uint64_t key = (std::uint64_t(std::uint32_t(o[0] >> 3)) * 0x9E3779B97F4A7C15ull) ^
                                      (std::uint64_t(std::uint32_t(o[1] >> 3)) * 0xC2B2AE3D27D4EB4Full) ^
                                      (std::uint64_t(std::uint32_t(o[2] >> 3)) * 0x165667B19E3779F9ull);
            return key ^ (key >> 29);
        };
        auto find = [&](const openvdb::Coord& o) -> std::uint32_t& {
            const std::size_t mask = slot.size() - 1;
            for (std::size_t h = hash(o) & mask;; h = (h + 1) & mask) {
                if (slot[h] == kEmpty || leaves[slot[h]].origin == o) return slot[h];
            }
        };
        std::vector<std::uint32_t> leafOf(writes.size());
        openvdb::Coord last = openvdb::Coord::max();
        std::uint32_t current = 0;
        for (std::size_t i = 0; i < writes.size(); ++i) {
            const openvdb::Coord o = writes[i].first & ~openvdb::Coord::ValueType(7);
            if (o != last) {
                last = o;
                std::uint32_t& at = find(o);
                if (at == kEmpty) {
                    at = std::uint32_t(leaves.size());
                    leaves.push_back({o});
                    if (2 * leaves.size() > slot.size()) rehash(slot, hash);
                }
                current = find(o);
            }
            leafOf[i] = current;
            ++leaves[current].count;
        }
        std::uint32_t begin = 0;
        for (Leaf& leaf : leaves) leaf.begin = begin, begin += leaf.count, leaf.count = 0;
        order.resize(writes.size());
        for (std::size_t i = 0; i < writes.size(); ++i) {
            Leaf& leaf = leaves[leafOf[i]];
            order[leaf.begin + leaf.count++] = std::uint32_t(i);
        }
    }

private:
    static constexpr std::uint32_t kEmpty = ~std::uint32_t(0);
    template<typename Hash>
    void rehash(std::vector<std::uint32_t>& slot, Hash&& hash) const
    {
        slot.assign(slot.size() * 2, kEmpty);
        const std::size_t mask = slot.size() - 1;
        for (std::uint32_t k = 0; k < leaves.size(); ++k) {
            std::size_t h = hash(leaves[k].origin) & mask;
            while (slot[h] != kEmpty) h = (h + 1) & mask;
            slot[h] = k;
        }
    }
};

/// Plans of at least this many writes are written leaf by leaf side by side (a Figure 10 layer's are
/// 31,000 on average).
constexpr std::size_t kParallelWrites = 4096;

} // namespace

openvdb::CoordBBox applyPlan(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed, const DepositPlan& plan, LeafBackup* backup)
{
    using LeafT = openvdb::FloatTree::LeafNodeType;
    using MaskLeafT = openvdb::MaskTree::LeafNodeType;
    auto acc = surface.getAccessor();
    auto mask = changed.getAccessor();
    openvdb::CoordBBox written;
    // Where a voxel has no leaf yet (a tile), setValue() decides as it always did whether to make one:
    // the trees come out the same.
    auto writeAlone = [&](const openvdb::Coord& ijk, float value, LeafT*& leaf, MaskLeafT*& maskLeaf) {
        const openvdb::Index offset = LeafT::coordToOffset(ijk);
        if (leaf) {
            leaf->setValueOn(offset, value);
        } else {
            acc.setValue(ijk, value);
            leaf = acc.probeLeaf(ijk);
        }
        if (maskLeaf) {
            maskLeaf->setValueOn(offset);
        } else {
            mask.setValueOn(ijk);
            maskLeaf = mask.probeLeaf(ijk);
        }
    };
    if (plan.writes.size() < kParallelWrites) {
        // A deposit's writes come by z-lines of its box: each run of them within one leaf looks its two
        // leaves up once and writes their buffers, instead of walking both trees down for every voxel
        // (on the slab scene the walks were a fifth of the writes' time).
        openvdb::Coord origin = openvdb::Coord::max();
        LeafT* leaf = nullptr;
        MaskLeafT* maskLeaf = nullptr;
        for (const auto& [ijk, value] : plan.writes) {
            const openvdb::Coord o = ijk & ~openvdb::Coord::ValueType(LeafT::DIM - 1);
            if (o != origin) {
                origin = o;
                if (backup) backup->keep(ijk);
                leaf = acc.probeLeaf(ijk);
                maskLeaf = mask.probeLeaf(ijk);
            }
            writeAlone(ijk, value, leaf, maskLeaf);
            written.expand(ijk);
        }
        return written;
    }
    // A layer's writes come neighbour after neighbour, the leaf changing at nearly every one, and wait
    // between rounds of plans made side by side. They are written leaf by leaf instead: each leaf
    // looked up (and kept) once, and the leaves there are already written side by side. Each voxel is
    // written once, so the order does not change what the grids hold.
    const WritesByLeaf byLeaf(plan.writes);
    struct Found { LeafT* leaf; MaskLeafT* mask; };
    std::vector<Found> found(byLeaf.leaves.size());
    for (std::size_t k = 0; k < byLeaf.leaves.size(); ++k) {
        const WritesByLeaf::Leaf& l = byLeaf.leaves[k];
        if (backup) backup->keep(l.origin);
        found[k] = {acc.probeLeaf(l.origin), mask.probeLeaf(l.origin)};
        if (found[k].leaf && found[k].mask) continue;
        for (std::uint32_t n = l.begin; n < l.begin + l.count; ++n) {  // a new leaf: made as before
            const auto& [ijk, value] = plan.writes[byLeaf.order[n]];
            writeAlone(ijk, value, found[k].leaf, found[k].mask);
        }
        found[k] = {nullptr, nullptr};  // written
    }
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, byLeaf.leaves.size(), 16), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t k = r.begin(); k != r.end(); ++k) {
            if (!found[k].leaf) continue;
            const WritesByLeaf::Leaf& l = byLeaf.leaves[k];
            for (std::uint32_t n = l.begin; n < l.begin + l.count; ++n) {
                const auto& [ijk, value] = plan.writes[byLeaf.order[n]];
                const openvdb::Index offset = LeafT::coordToOffset(ijk);
                found[k].leaf->setValueOn(offset, value);
                found[k].mask->setValueOn(offset);
            }
        }
    });
    for (const auto& [ijk, value] : plan.writes) written.expand(ijk);
    return written;
}

} // namespace snow::_internal
