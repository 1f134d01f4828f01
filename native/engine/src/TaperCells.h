// Internal: where a draped layer's rim taper (DrapedLayer::taperAtRims) keeps its search's state, by
// z-lines over the nodes' box or by 8^3 blocks of it: one interface, slot(ijk) a voxel's cell and
// neighbour(slot, k) its k-th of 26 neighbours.
#pragma once

#include "BlockSlots.h"

#include <openvdb/openvdb.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <iterator>
#include <memory>
#include <new>
#include <vector>

namespace snow::_internal {

/// What the rim taper's search keeps for a voxel: the highest layer its way from a rim allows, and the
/// slack (tan of the slope the limit leaves) its steps are weighed by.
struct TaperCell
{
    float highest;
    float slack;
};

/// The 26 neighbour directions of the taper's search, in the order its steps are tried.
inline openvdb::Coord taperDirection(int k)
{
    const int n = k < 13 ? k : k + 1;  // the centre (13) left out
    return openvdb::Coord(n / 9 - 1, (n / 3) % 3 - 1, n % 3 - 1);
}

/// Which taper cells are nodes, a bit a slot (both layouts keep them so): set and test.
inline void setNodeBit(std::uint64_t* nodes, std::size_t at) { nodes[at >> 6] |= std::uint64_t(1) << (at & 63); }
inline bool nodeBit(const std::uint64_t* nodes, std::size_t at) { return (nodes[at >> 6] >> (at & 63)) & 1; }

/// A thread's scratch for TaperCellsByLines, kept from layer to layer: the cells (never filled: which
/// are nodes is kept in bits, and only a node's cell is read) and the bits.
struct KeptTaperCells
{
    std::unique_ptr<TaperCell[]> cells;
    std::size_t capacity = 0;
    std::vector<std::uint64_t> nodes;
    /// Free the scratch if it takes more than @a bytes.
    void release(std::size_t bytes)
    {
        if (capacity * sizeof(TaperCell) + nodes.capacity() * sizeof(std::uint64_t) > bytes) *this = KeptTaperCells();
    }
};

/// The taper's cells by z-lines over the nodes' box (grown by one voxel): a neighbour is a fixed offset
/// away. Which cells are nodes is kept in bits: the cells are not filled (filling a box of them, 0.4-0.7
/// million cells on the Figure 10 bunny, was most of the taper's serial time), and a neighbour that is
/// no node costs a bit's test, not its cell's cache line.
class TaperCellsByLines
{
public:
    TaperCellsByLines(KeptTaperCells& kept, const openvdb::Coord& lo, const openvdb::Coord& dim)
        : mLo(lo), mDim(dim), mCount(std::size_t(dim[0]) * std::size_t(dim[1]) * std::size_t(dim[2]))
    {
        if (kept.capacity < mCount) {
            kept.cells.reset();  // the old one first: never both at once
            kept.cells.reset(new TaperCell[mCount]);
            kept.capacity = mCount;
        }
        kept.nodes.assign((mCount + 63) / 64, 0);
        mCells = kept.cells.get();
        mNodes = kept.nodes.data();
        for (int k = 0; k < 26; ++k) {
            const openvdb::Coord d = taperDirection(k);
            mOffsets[k] = (std::ptrdiff_t(d[0]) * dim[1] + d[1]) * dim[2] + d[2];
        }
    }
    std::size_t slot(const openvdb::Coord& ijk) const
    {
        return (std::size_t(ijk[0] - mLo[0]) * std::size_t(mDim[1]) + std::size_t(ijk[1] - mLo[1])) * std::size_t(mDim[2]) +
               std::size_t(ijk[2] - mLo[2]);
    }
    std::size_t neighbour(std::size_t at, int k) const { return std::size_t(std::ptrdiff_t(at) + mOffsets[k]); }
    void addNode(std::size_t at, TaperCell cell)
    {
        mCells[at] = cell;
        setNodeBit(mNodes, at);
    }
    bool isNode(std::size_t at) const { return nodeBit(mNodes, at); }
    TaperCell& operator[](std::size_t at) { return mCells[at]; }
    /// The cells for the parallel rounds' inner loop: the pointers and the offsets copied into a small
    /// value that the loop keeps in registers (through the cells themselves, the compiler read the data
    /// pointer and each offset again after every atomic operation on a cell).
    struct View
    {
        TaperCell* cells;
        const std::uint64_t* nodes;
        std::ptrdiff_t offsets[26];
        std::size_t neighbour(std::size_t at, int k) const { return std::size_t(std::ptrdiff_t(at) + offsets[k]); }
        bool isNode(std::size_t at) const { return nodeBit(nodes, at); }
        TaperCell& operator[](std::size_t at) const { return cells[at]; }
    };
    View view()
    {
        View v{mCells, mNodes, {}};
        std::copy(std::begin(mOffsets), std::end(mOffsets), std::begin(v.offsets));
        return v;
    }
    /// How many slots there are: slot() < slotCount().
    std::size_t slotCount() const { return mCount; }

private:
    openvdb::Coord mLo, mDim;
    std::size_t mCount;
    TaperCell* mCells;
    std::uint64_t* mNodes;
    std::ptrdiff_t mOffsets[26];
};

/// The taper's cells by 8^3 blocks (z fastest) of the nodes' box, zero pages until touched: only the
/// blocks holding nodes and their neighbours are ever faulted in. By z-lines, a 0.4 m layer's nodes on
/// the 512^3 bunny (a shell over a box of 16 million voxels on average) touched a page in nearly every
/// column, and the cells took 128 MB a layer. Which cells are nodes is kept in bits.
class TaperCellsByBlocks
{
public:
    TaperCellsByBlocks(const openvdb::Coord& lo, const openvdb::Coord& dim) : mSlots(lo, dim)
    {
        mCells = callocArray<TaperCell>(mSlots.count());
        mNodes.assign((mSlots.count() + 63) / 64, 0);
    }
    std::size_t slot(const openvdb::Coord& ijk) const { return mSlots.slot(ijk); }
    /// Within a block a fixed step; across a face, the next block's slot.
    std::size_t neighbour(std::size_t at, int k) const
    {
        const openvdb::Coord d = taperDirection(k);
        const int x = int((at >> 6) & 7) + d[0], y = int((at >> 3) & 7) + d[1], z = int(at & 7) + d[2];
        if (unsigned(x) < 8u && unsigned(y) < 8u && unsigned(z) < 8u) {
            return std::size_t(std::ptrdiff_t(at) + (d[0] << 6) + (d[1] << 3) + d[2]);
        }
        std::size_t block = at >> 9;
        const std::size_t nz = std::size_t(mSlots.blockDim[2]), ny = std::size_t(mSlots.blockDim[1]);
        const std::size_t bz = block % nz, rest = block / nz, by = rest % ny, bx = rest / ny;
        block = (std::size_t(std::ptrdiff_t(bx) + (x >> 3)) * ny + std::size_t(std::ptrdiff_t(by) + (y >> 3))) * nz +
                std::size_t(std::ptrdiff_t(bz) + (z >> 3));
        return (block << 9) | std::size_t(((x & 7) << 6) | ((y & 7) << 3) | (z & 7));
    }
    void addNode(std::size_t at, TaperCell cell)
    {
        mCells.get()[at] = cell;
        setNodeBit(mNodes.data(), at);
    }
    bool isNode(std::size_t at) const { return nodeBit(mNodes.data(), at); }
    TaperCell& operator[](std::size_t at) { return mCells.get()[at]; }
    /// As TaperCellsByLines::view(): here the cells themselves (large boxes only, where a neighbour
    /// across a block's face is computed anyway).
    TaperCellsByBlocks& view() { return *this; }
    std::size_t slotCount() const { return mSlots.count(); }

private:
    BlockSlots mSlots;
    CallocArray<TaperCell> mCells;
    std::vector<std::uint64_t> mNodes;
};

} // namespace snow::_internal
