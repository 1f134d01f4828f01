// Internal: one bit per voxel of a dense box, a z-line's 64 voxels to a word, for the draped layer's
// box dilation: a few word operations per 64 voxels where a byte per voxel took a pass per voxel and
// axis, and the voxels set are visited without reading the others.
#pragma once

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstdint>
#include <vector>

namespace snow::_internal {

class BoxBits
{
public:
    BoxBits() : BoxBits(0, 0, 0) {}
    /// An empty box of @a nx x @a ny x @a nz voxels (x slowest, z fastest, as the layer's Box).
    BoxBits(int nx, int ny, int nz)
        : mNx(nx), mNy(ny), mNz(nz), mWords((nz + 63) / 64), mBits(std::size_t(nx) * ny * mWords, 0) {}

    void set(int x, int y, int z) { mBits[word(x, y, z >> 6)] |= std::uint64_t(1) << (z & 63); }
    bool test(int x, int y, int z) const { return (mBits[word(x, y, z >> 6)] >> (z & 63)) & 1; }

    /// Voxel (x, y, z)'s bit is bit z & 63 of word wordOf(x, y, z) in words(); its neighbours along x
    /// and y lie stride(0) and stride(1) words away, along z the next bit: for loops that step from
    /// voxel to voxel (the draped layer's flood) without recomputing the index.
    std::size_t wordOf(int x, int y, int z) const { return word(x, y, z >> 6); }
    std::size_t stride(int axis) const { return axis == 0 ? std::size_t(mNy) * std::size_t(mWords) : std::size_t(mWords); }
    std::uint64_t* words() { return mBits.data(); }
    const std::uint64_t* words() const { return mBits.data(); }

    /// The voxels within @a reach voxels (Chebyshev: any of the 26 directions) of a set one, clipped
    /// to the box: the box dilation, axis by axis, in parallel.
    BoxBits dilated(int reach) const
    {
        BoxBits out = *this;
        for (int left = reach; left > 0; left -= 63) out.dilateZ(std::min(left, 63));
        out = out.dilatedAlong(reach, /*alongX=*/false);
        return out.dilatedAlong(reach, /*alongX=*/true);
    }

    /// body(local, x, y, z) for every voxel set, z fastest; in parallel over x slabs (each slab in
    /// order), each task with its own local = makeLocal() (accessors, say: a thread-specific lookup per
    /// voxel cost a draped layer 2.7% of its time).
    template<typename MakeLocal, typename Body>
    void forEachSet(MakeLocal&& makeLocal, Body&& body) const
    {
        forEachWord(makeLocal, [&](auto& local, int x, int y, int w, std::uint64_t bits) {
            for (; bits; bits &= bits - 1) body(local, x, y, w * 64 + __builtin_ctzll(bits));
        });
    }

    /// body(local, x, y, w, bits) for every word of a z-line with a voxel set, bits its voxels
    /// w * 64 + i (bit i), as forEachSet(): a caller that can rule voxels out 64 at a time does so.
    template<typename MakeLocal, typename Body>
    void forEachWord(MakeLocal&& makeLocal, Body&& body) const
    {
        tbb::parallel_for(tbb::blocked_range<int>(0, mNx, 1), [&](const tbb::blocked_range<int>& r) {
            auto local = makeLocal();
            for (int x = r.begin(); x != r.end(); ++x) {
                for (int y = 0; y < mNy; ++y) {
                    for (int w = 0; w < mWords; ++w) {
                        if (const std::uint64_t bits = mBits[word(x, y, w)]) body(local, x, y, w, bits);
                    }
                }
            }
        });
    }

private:
    std::size_t word(int x, int y, int w) const { return (std::size_t(x) * mNy + std::size_t(y)) * mWords + std::size_t(w); }

    /// Each z-line dilated by @a reach < 64 voxels, in place.
    void dilateZ(int reach)
    {
        const std::uint64_t lastMask = (mNz & 63) ? (std::uint64_t(1) << (mNz & 63)) - 1 : ~std::uint64_t(0);
        std::vector<std::uint64_t> line(static_cast<std::size_t>(mWords));
        for (std::size_t first = 0; first < mBits.size(); first += std::size_t(mWords)) {
            std::copy(mBits.begin() + std::ptrdiff_t(first), mBits.begin() + std::ptrdiff_t(first) + mWords, line.begin());
            for (int w = 0; w < mWords; ++w) {
                const std::uint64_t below = w > 0 ? line[std::size_t(w - 1)] : 0, here = line[std::size_t(w)],
                                    above = w + 1 < mWords ? line[std::size_t(w + 1)] : 0;
                std::uint64_t grown = here;
                for (int s = 1; s <= reach; ++s) {
                    grown |= (here << s) | (below >> (64 - s)) | (here >> s) | (above << (64 - s));
                }
                mBits[first + std::size_t(w)] = w + 1 == mWords ? grown & lastMask : grown;
            }
        }
    }

    /// A copy dilated by @a reach voxels along x (or y): each word the OR of the words up to reach
    /// lines either side.
    BoxBits dilatedAlong(int reach, bool alongX) const
    {
        BoxBits out(mNx, mNy, mNz);
        const int n = alongX ? mNx : mNy;
        tbb::parallel_for(tbb::blocked_range<int>(0, mNx, 1), [&](const tbb::blocked_range<int>& r) {
            for (int x = r.begin(); x != r.end(); ++x) {
                for (int y = 0; y < mNy; ++y) {
                    const int t = alongX ? x : y;
                    for (int other = std::max(t - reach, 0); other <= std::min(t + reach, n - 1); ++other) {
                        const std::size_t from = alongX ? word(other, y, 0) : word(x, other, 0), to = word(x, y, 0);
                        for (int w = 0; w < mWords; ++w) out.mBits[to + std::size_t(w)] |= mBits[from + std::size_t(w)];
                    }
                }
            }
        });
        return out;
    }

    int mNx, mNy, mNz, mWords;
    std::vector<std::uint64_t> mBits;
};

} // namespace snow::_internal
