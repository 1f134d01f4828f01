// Internal: a monotone priority queue for Dijkstra searches with non-negative float keys (a draped
// layer's rim taper and air march, DrapedLayer).
#pragma once

#include <cstdint>
#include <cstring>
#include <limits>
#include <utility>
#include <vector>

namespace snow::_internal {

/// A monotone priority queue of voxels (a radix heap) by non-negative float key: each key pushed is at
/// least the last one popped, as in a Dijkstra search with steps >= 0. Non-negative floats order as
/// their bits do; a key goes to the bucket of the highest bit in which it differs from the last popped
/// key, and a push or pop costs O(1) amortized instead of a binary heap's O(log n) cache misses. A key
/// below the last popped one (a rounding in the air march's updates) is still popped, if out of turn:
/// the searches here end in the same state in any order.
class RadixQueue
{
public:
    bool empty() const { return mCount == 0; }
    void push(float key, std::size_t value)
    {
        const std::uint32_t bits = toBits(key);
        mBuckets[bucketOf(bits)].emplace_back(bits, value);
        ++mCount;
    }
    /// The entry with the least key (any of them, when several share it).
    std::pair<float, std::size_t> pop()
    {
        if (mBuckets[0].empty()) {
            int i = 1;
            while (mBuckets[i].empty()) ++i;
            std::uint32_t least = std::numeric_limits<std::uint32_t>::max();
            for (const auto& entry : mBuckets[i]) least = std::min(least, entry.first);
            mLast = least;
            for (const auto& entry : mBuckets[i]) mBuckets[bucketOf(entry.first)].push_back(entry);  // all lower
            mBuckets[i].clear();
        }
        const auto [bits, value] = mBuckets[0].back();
        mBuckets[0].pop_back();
        --mCount;
        float key;
        std::memcpy(&key, &bits, sizeof key);
        return {key, value};
    }

private:
    static std::uint32_t toBits(float key)
    {
        std::uint32_t bits;
        std::memcpy(&bits, &key, sizeof bits);
        return bits;
    }
    int bucketOf(std::uint32_t bits) const { return bits == mLast ? 0 : 32 - __builtin_clz(bits ^ mLast); }
    std::vector<std::pair<std::uint32_t, std::size_t>> mBuckets[33];
    std::uint32_t mLast = 0;
    std::size_t mCount = 0;
};

} // namespace snow::_internal
