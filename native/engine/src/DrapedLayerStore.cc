// Internal: a draped layer's windows on phi_D and phi_S and its air march's scratch (Deposit.h's
// DrapedLayer::Window, WrittenByLines and WrittenByBlocks): how a layer reads and keeps voxels, apart
// from what it computes with them (DrapedLayer.cc).
#include "Deposit.h"

#include <algorithm>
#include <cstdint>
#include <memory>
#include <vector>

namespace snow::_internal {

__attribute__((noinline)) float DrapedLayer::Window::Reader::outside(const openvdb::Coord& ijk) const
{
    return grid.getValue(ijk);
}

DrapedLayer::Window::Window(const openvdb::FloatGrid& grid, const Box& box)
{
    static_assert(openvdb::FloatTree::LeafNodeType::LOG2DIM == 3, "Reader::getValue assumes 8^3 leaves");
    const openvdb::Coord last = box.lo + box.dim - openvdb::Coord(1);
    mBlocks = Box(openvdb::Coord(box.lo[0] >> 3, box.lo[1] >> 3, box.lo[2] >> 3),
                  openvdb::Coord(last[0] >> 3, last[1] >> 3, last[2] >> 3));
    mTable.resize(mBlocks.size());
    auto acc = grid.getConstAccessor();
    openvdb::Coord b;
    for (b[0] = mBlocks.lo[0]; b[0] < mBlocks.lo[0] + mBlocks.dim[0]; ++b[0]) {
        for (b[1] = mBlocks.lo[1]; b[1] < mBlocks.lo[1] + mBlocks.dim[1]; ++b[1]) {
            for (b[2] = mBlocks.lo[2]; b[2] < mBlocks.lo[2] + mBlocks.dim[2]; ++b[2]) {
                const openvdb::Coord origin(b[0] << 3, b[1] << 3, b[2] << 3);
                const float*& block = mTable[mBlocks.at(b)];
                if (const auto* leaf = acc.probeConstLeaf(origin)) {
                    block = leaf->buffer().data();
                    continue;
                }
                const float tile = acc.getValue(origin);
                auto same = std::find_if(mTiles.begin(), mTiles.end(), [&](const auto& t) { return t.first == tile; });
                if (same == mTiles.end()) {
                    mTiles.emplace_back(tile, std::vector<float>(openvdb::FloatTree::LeafNodeType::SIZE, tile));
                    same = mTiles.end() - 1;
                }
                block = same->second.data();
            }
        }
    }
}

namespace {
/// WrittenByLines' storage, one per thread.
struct MarchScratch
{
    std::unique_ptr<float[]> value;
    std::size_t capacity = 0;  ///< of value, in floats
    std::vector<std::uint8_t> flags;
};
thread_local MarchScratch tMarchScratch;
} // namespace

DrapedLayer::WrittenByLines::WrittenByLines(const Box& box)
    : mBox(box), mStride{std::ptrdiff_t(box.dim[1]) * box.dim[2], box.dim[2], 1}
{
    MarchScratch& kept = tMarchScratch;
    if (kept.capacity < box.size()) {
        kept.value.reset(new float[box.size()]);
        kept.capacity = box.size();
    }
    kept.flags.assign(box.size(), 0);
    mValue = kept.value.get();
    mFlags = kept.flags.data();
}

DrapedLayer::WrittenByLines::~WrittenByLines()
{
    MarchScratch& kept = tMarchScratch;
    if (kept.capacity * sizeof(float) + kept.flags.capacity() > kKeptScratchBytes) {
        kept.value.reset();
        kept.capacity = 0;
        std::vector<std::uint8_t>().swap(kept.flags);
    }
}

DrapedLayer::WrittenByBlocks::WrittenByBlocks(const Box& box)
    : mSlots(box.lo, box.dim), mValue(new float[mSlots.count()]), mFlags(callocArray<std::uint8_t>(mSlots.count()))
{
}

} // namespace snow::_internal
