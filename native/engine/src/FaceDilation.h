// Internal: a mask grown by one voxel towards its six face neighbours, on the leaves' bit words.
#pragma once

#include <openvdb/openvdb.h>

#include <array>
#include <cstdint>
#include <vector>

namespace snow::_internal {

/// What tools::dilateActiveValues(tree, 1, NN_FACE, IGNORE_TILES) does to @a mask's active voxels,
/// done on the leaves' 64-bit words (a word is an x slab of 8 x 8 voxels, y by bytes, z by bits): a
/// few shifts a word, and the words leaving a leaf's faces OR-ed into its neighbours. The
/// re-initialization grows every buffer's changed voxels so; through Morphology it cost a quarter of
/// the re-initialization on the slab scene (0.21 of 0.82 s, 131 calls, about 1.6 ms each), nearly half
/// of it zeroing the node tables of the trees it sets up for a few hundred leaves. Active tiles are left
/// as they are.
inline void dilateFacesOnce(openvdb::MaskTree& mask)
{
    using LeafT = openvdb::MaskTree::LeafNodeType;
    using Word = std::uint64_t;
    using Words = std::array<Word, 8>;
    static_assert(LeafT::DIM == 8, "leaves of 8^3 voxels: one 64-bit word per x slab");
    constexpr Word kZLow = 0x0101010101010101ull, kZHigh = 0x8080808080808080ull;
    constexpr Word kYLow = 0x00000000000000FFull, kYHigh = 0xFF00000000000000ull;
    auto wordsOf = [](const LeafT& leaf) {
        Words w;
        for (int x = 0; x < 8; ++x) w[std::size_t(x)] = leaf.getValueMask().template getWord<Word>(openvdb::Index(x));
        return w;
    };
    struct Spill
    {
        openvdb::Coord origin;
        Words words;
    };
    std::vector<std::pair<LeafT*, Words>> grown;
    std::vector<Spill> spills;
    for (auto leaf = mask.beginLeaf(); leaf; ++leaf) {
        const Words w = wordsOf(*leaf);
        Words g{};
        Words low{}, high{};  // what leaves the -y / +y faces, by x slab
        Words back{}, front{};  // what leaves the -z / +z faces, by x slab
        bool any = false;
        for (int x = 0; x < 8; ++x) {
            const Word v = w[std::size_t(x)];
            any = any || v;
            Word d = v | ((v << 1) & ~kZLow) | ((v >> 1) & ~kZHigh) | (v << 8) | (v >> 8);
            if (x > 0) d |= w[std::size_t(x - 1)];
            if (x < 7) d |= w[std::size_t(x + 1)];
            g[std::size_t(x)] = d;
            low[std::size_t(x)] = (v & kYLow) << 56;
            high[std::size_t(x)] = (v & kYHigh) >> 56;
            back[std::size_t(x)] = (v & kZLow) << 7;
            front[std::size_t(x)] = (v & kZHigh) >> 7;
        }
        if (!any) continue;
        grown.emplace_back(&*leaf, g);
        const openvdb::Coord o = leaf->origin();
        auto spill = [&](const openvdb::Coord& offset, const Words& words) {
            for (const Word v : words) {
                if (v) {
                    spills.push_back({o + offset, words});
                    return;
                }
            }
        };
        spill(openvdb::Coord(-8, 0, 0), Words{0, 0, 0, 0, 0, 0, 0, w[0]});
        spill(openvdb::Coord(8, 0, 0), Words{w[7], 0, 0, 0, 0, 0, 0, 0});
        spill(openvdb::Coord(0, -8, 0), low);
        spill(openvdb::Coord(0, 8, 0), high);
        spill(openvdb::Coord(0, 0, -8), back);
        spill(openvdb::Coord(0, 0, 8), front);
    }
    // Written only now, so every leaf grew from its own words as they were.
    for (auto& [leaf, words] : grown) {
        for (int x = 0; x < 8; ++x) leaf->getValueMask().template getWord<Word>(openvdb::Index(x)) = words[std::size_t(x)];
    }
    openvdb::tree::ValueAccessor<openvdb::MaskTree> acc(mask);
    for (const Spill& s : spills) {
        if (acc.isValueOn(s.origin) && !acc.probeConstLeaf(s.origin)) continue;  // inside an active tile
        LeafT* leaf = acc.touchLeaf(s.origin);
        for (int x = 0; x < 8; ++x) leaf->getValueMask().template getWord<Word>(openvdb::Index(x)) |= s.words[std::size_t(x)];
    }
}

} // namespace snow::_internal
