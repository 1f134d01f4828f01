// Internal: a draped layer's rim taper (Deposit.h's DrapedLayer::taperAtRims): the highest layer each
// voxel may take, a shortest-path search from the rims, serial or in parallel rounds (DrapedLayer.cc builds
// the layer round it).
#include "Deposit.h"

#include "RadixQueue.h"
#include "TaperCells.h"
#include "TaperRounds.h"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace snow::_internal {

void DrapedLayer::taperAtRims(const std::vector<openvdb::Coord>& rims, ScratchLayout layout)
{
    // The highest layer each voxel may take so that the new surface nowhere rises faster than the limit
    // allows from a rim (a voxel whose foot is past the limit): the shortest path from a rim, each step
    // weighed by the tangent of the slope the limit leaves there (26-neighbour Dijkstra over the
    // layer's voxels). Without it a layer ended sideways in a step as high as itself where the surface
    // steepens: at a ground's edge, layer on layer, the snow stood in a vertical wall flush with the
    // edge (16% of a flat slab's snow surface past the limit); and on a face just inside the limit a
    // layer may only thicken as slowly as the little slope left there lets it.
    if (mVoxels.empty()) return;
    // The search's state by voxel of the nodes' bounding box grown by one, so a voxel's 26 neighbours
    // lie in the box. The nodes' box, not the layer's (a widest radius each way): on the Figure 10 bunny
    // and its 512^3 version the layer's box was on average 2.2 and 2.0 times larger, and at 512^3 it
    // held 33 million voxels, 264 MB of cells to fill and fault in for each layer.
    openvdb::CoordBBox nodes;
    for (const Voxel& v : mVoxels) nodes.expand(v.ijk);
    for (const openvdb::Coord& ijk : rims) nodes.expand(ijk);
    const Box box(nodes.min() - openvdb::Coord(1), nodes.max() + openvdb::Coord(1));
    // Only the rims beside a layer voxel start the search: one among rims only updates nothing (Figure
    // 10 has two rims in three so, Figure 11 five in six).
    BoxBits layerBits(box.dim[0], box.dim[1], box.dim[2]);
    for (const Voxel& v : mVoxels) layerBits.set(v.ijk[0] - box.lo[0], v.ijk[1] - box.lo[1], v.ijk[2] - box.lo[2]);
    const BoxBits besideLayer = layerBits.dilated(1);
    std::vector<openvdb::Coord> seeds;
    for (const openvdb::Coord& ijk : rims) {
        if (besideLayer.test(ijk[0] - box.lo[0], ijk[1] - box.lo[1], ijk[2] - box.lo[2])) seeds.push_back(ijk);
    }
    if (byBlocks(layout, box.size())) {
        TaperCellsByBlocks cells(box.lo, box.dim);
        taperWith(cells, rims, seeds);
    } else {
        // Scratch kept from layer to layer (a fresh one page-faulted in every layer); safe per thread
        // since the only wait on TBB in the search is isolated, so no other layer runs on this thread
        // in between.
        thread_local KeptTaperCells kept;
        {
            TaperCellsByLines cells(kept, box.lo, box.dim);
            taperWith(cells, rims, seeds);
        }
        kept.release(kKeptScratchBytes);
    }
    keptTaperRounds().release(kKeptScratchBytes);
}

template<typename Cells>
void DrapedLayer::taperWith(Cells& cells, const std::vector<openvdb::Coord>& rims, const std::vector<openvdb::Coord>& seedRims)
{
    constexpr float kNone = std::numeric_limits<float>::max();
    for (const Voxel& v : mVoxels) cells.addNode(cells.slot(v.ijk), TaperCell{kNone, v.slack});
    for (const openvdb::Coord& ijk : rims) cells.addNode(cells.slot(ijk), TaperCell{0.0f, 0.0f});
    std::vector<std::size_t> seeds;
    seeds.reserve(seedRims.size());
    for (const openvdb::Coord& ijk : seedRims) seeds.push_back(cells.slot(ijk));
    const float dx = float(mDx);
    float steps[26];
    for (int k = 0; k < 26; ++k) {
        const openvdb::Coord d = taperDirection(k);
        steps[k] = dx * float(std::sqrt(double(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])));
    }
    // A step's cost: its length times the mean slack of its two ends. One expression for both searches
    // below, which must give the same values bit for bit. Smallest first; the order among equal values
    // is free: with steps >= 0 and rounding monotone, the values are the least over all paths whatever
    // order ties are settled in (and whatever the cells' layout).
    auto stepCost = [steps](int k, float a, float b) { return steps[k] * 0.5f * (a + b); };
    // A rim taper of maxHeight() or more limits no layer (forEachLowered takes the least of it and a
    // height of at most maxHeight()): the search stops there, leaving the voxels further in above it.
    if (tbb::this_task_arena::max_concurrency() > 1 && seeds.size() >= kParallelTaperSeeds) {
        // In rounds, in parallel: each relaxes from every voxel lowered in the last. A voxel's value
        // comes out the least over its paths of the same sums, whatever the order the relaxations
        // happen in (steps >= 0, rounding monotone), so the taper is bit for bit the search's below;
        // values past maxHeight() are written only from voxels at or under it, as there. Isolated: a
        // thread waiting here runs no other layer, which would reuse its cells.
        //
        // A round's voxels are bits over the cells' slots, taken in slot order: each task sweeps its
        // own stretch of the cells, their neighbours a fixed stride away. Taken as a list in the order
        // they were lowered (by whichever thread), the voxels lay all over the box: every one read its
        // 26 neighbours' cache lines cold, and the other thread wrote the same lines; the search took
        // 7.06 s of Figure 10's 25 frames on one thread and 6.18 s on two.
        TaperRounds& rounds = keptTaperRounds();
        rounds.begin(cells.slotCount());
        for (const std::size_t at : seeds) rounds.queue(at);
        tbb::this_task_arena::isolate([&] {
            while (rounds.next()) {
                tbb::parallel_for(rounds.range(), [&](const tbb::blocked_range<std::size_t>& r) {
                    auto&& taskCells = cells.view();
                    const double maxHeight = mMaxHeight;
                    const auto cost = stepCost;  // the task's own copy, kept in registers
                    TaperRounds::Queuer queuer(rounds);
                    rounds.forEachTaken(r, [&](std::size_t at) __attribute__((always_inline)) {
                        float h;
                        __atomic_load(&taskCells[at].highest, &h, __ATOMIC_RELAXED);
                        if (double(h) > maxHeight) return;
                        const float slack = taskCells[at].slack;
                        for (int k = 0; k < 26; ++k) {
                            const std::size_t n = taskCells.neighbour(at, k);
                            if (!taskCells.isNode(n)) continue;
                            TaperCell& other = taskCells[n];
                            float old;
                            __atomic_load(&other.highest, &old, __ATOMIC_RELAXED);
                            float next = h + cost(k, slack, other.slack);
                            while (next < old) {
                                if (__atomic_compare_exchange(&other.highest, &old, &next, false, __ATOMIC_RELAXED, __ATOMIC_RELAXED)) {
                                    if (double(next) <= maxHeight) queuer.queue(n);
                                    break;
                                }
                            }
                        }
                    });
                });
            }
        });
    } else {  // one thread: Dijkstra's search, each voxel settled once
        RadixQueue queue;
        for (const std::size_t at : seeds) queue.push(0.0f, at);
        while (!queue.empty()) {
            const auto [h, at] = queue.pop();
            if (double(h) > mMaxHeight) break;
            const TaperCell self = cells[at];
            if (h > self.highest) continue;
            for (int k = 0; k < 26; ++k) {
                const std::size_t n = cells.neighbour(at, k);
                if (!cells.isNode(n)) continue;
                TaperCell& other = cells[n];
                const float next = h + stepCost(k, self.slack, other.slack);
                if (next < other.highest) {
                    other.highest = next;
                    if (double(next) <= mMaxHeight) queue.push(next, n);
                }
            }
        }
    }
    for (Voxel& v : mVoxels) v.rim = cells[cells.slot(v.ijk)].highest;
}

} // namespace snow::_internal
