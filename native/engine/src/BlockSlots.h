// Internal: slots of a box's voxels by leaf-sized (8^3, z fastest) blocks, for scratch that should touch
// only the pages of the blocks a search reaches (a draped layer's march and rim taper).
#pragma once

#include <openvdb/openvdb.h>

#include <cstddef>
#include <cstdlib>
#include <memory>
#include <new>

namespace snow::_internal {

/// The 8^3 blocks covering the box from @a lo, @a dim voxels wide; a voxel's slot is its block's index
/// times 512 plus its offset in the block.
struct BlockSlots
{
    BlockSlots() = default;
    BlockSlots(const openvdb::Coord& lo, const openvdb::Coord& dim) : blockLo(lo[0] >> 3, lo[1] >> 3, lo[2] >> 3)
    {
        const openvdb::Coord hi = lo + dim - openvdb::Coord(1);
        blockDim = openvdb::Coord(hi[0] >> 3, hi[1] >> 3, hi[2] >> 3) - blockLo + openvdb::Coord(1);
    }
    std::size_t count() const
    {
        return (std::size_t(blockDim[0]) * std::size_t(blockDim[1]) * std::size_t(blockDim[2])) << 9;
    }
    std::size_t slot(const openvdb::Coord& ijk) const
    {
        const std::size_t block = (std::size_t((ijk[0] >> 3) - blockLo[0]) * std::size_t(blockDim[1]) +
                                   std::size_t((ijk[1] >> 3) - blockLo[1])) * std::size_t(blockDim[2]) +
                                  std::size_t((ijk[2] >> 3) - blockLo[2]);
        return (block << 9) | std::size_t(((ijk[0] & 7) << 6) | ((ijk[1] & 7) << 3) | (ijk[2] & 7));
    }
    openvdb::Coord blockLo, blockDim;
};

/// Scratch of @a n zeroed Ts from std::calloc: a large one is fresh zero pages, so only the pages of
/// the blocks a search reaches are ever touched (zeroed by hand, every page of it was written first).
struct CallocFree
{
    void operator()(void* p) const { std::free(p); }
};
template<typename T>
using CallocArray = std::unique_ptr<T[], CallocFree>;
template<typename T>
CallocArray<T> callocArray(std::size_t n)
{
    CallocArray<T> a(static_cast<T*>(std::calloc(n, sizeof(T))));
    if (!a) throw std::bad_alloc();
    return a;
}

} // namespace snow::_internal
