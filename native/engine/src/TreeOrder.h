// Internal: the order in which a float tree's voxels lie in OpenVDB's sparse tree, for lists that must
// be summed or written in that order.
#pragma once

#include <openvdb/openvdb.h>

#include <algorithm>
#include <cstdint>
#include <limits>
#include <tuple>
#include <utility>
#include <vector>

namespace snow::_internal {

/// A voxel's place in a float tree's order: its root tile (4096 voxels a side), then its offsets in the
/// internal nodes (128 and 8) and its leaf, each x, y, z major. Comparing these tuples is the order.
inline auto treeOrderKey(const openvdb::Coord& c)
{
    auto part = [&](int shift, int bits) {
        const int m = (1 << bits) - 1;
        return (((c[0] >> shift) & m) << (2 * bits)) | (((c[1] >> shift) & m) << bits) | ((c[2] >> shift) & m);
    };
    return std::make_tuple(c[0] >> 12, c[1] >> 12, c[2] >> 12, part(7, 5), part(3, 4), part(0, 3));
}

/// The indices of @a items sorted by treeOrderKey(@a coordOf(item)), ties (the same voxel) by index. Where
/// the items' root tiles span few enough tiles, each key is packed into 64 bits (the tiles relative to the
/// lowest, then the 36 bits of node offsets) and those are sorted: the same order, about three times
/// faster than comparing tuples (a draped layer sorts ~20,000 voxels of the objects under it).
template<typename T, typename CoordOf>
std::vector<std::size_t> treeOrder(const std::vector<T>& items, CoordOf&& coordOf)
{
    std::vector<std::size_t> order;
    if (items.empty()) return order;
    int lo[3], hi[3];
    for (int a = 0; a < 3; ++a) lo[a] = std::numeric_limits<int>::max(), hi[a] = std::numeric_limits<int>::min();
    for (const T& item : items) {
        const openvdb::Coord c = coordOf(item);
        for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], c[a] >> 12), hi[a] = std::max(hi[a], c[a] >> 12);
    }
    int bits = 0;
    for (int a = 0; a < 3; ++a) {
        while ((std::uint64_t(std::int64_t(hi[a]) - lo[a]) >> bits) != 0) ++bits;
    }
    auto takeSorted = [&](auto& keys) {  // keys: (key, index) pairs, into order
        std::sort(keys.begin(), keys.end());
        order.reserve(keys.size());
        for (const auto& key : keys) order.push_back(key.second);
    };
    if (3 * bits + 36 <= 64) {
        std::vector<std::pair<std::uint64_t, std::size_t>> keys;
        keys.reserve(items.size());
        for (std::size_t i = 0; i < items.size(); ++i) {
            const openvdb::Coord c = coordOf(items[i]);
            const auto [r0, r1, r2, p7, p3, p0] = treeOrderKey(c);
            std::uint64_t root = (std::uint64_t(r0 - lo[0]) << (2 * bits)) | (std::uint64_t(r1 - lo[1]) << bits) |
                                 std::uint64_t(r2 - lo[2]);
            keys.emplace_back((root << 36) | (std::uint64_t(p7) << 21) | (std::uint64_t(p3) << 9) | std::uint64_t(p0),
                              i);
        }
        takeSorted(keys);
        return order;
    }
    std::vector<std::pair<decltype(treeOrderKey(openvdb::Coord())), std::size_t>> keys;
    keys.reserve(items.size());
    for (std::size_t i = 0; i < items.size(); ++i) keys.emplace_back(treeOrderKey(coordOf(items[i])), i);
    takeSorted(keys);
    return order;
}

} // namespace snow::_internal
