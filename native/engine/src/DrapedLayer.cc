// Internal: the layer draped over phi_D where a deposit's raise holds nothing (Deposit.h's DrapedLayer):
// its flood, feet, lists, measures and plans with the air march above them; the rim taper is
// DrapedLayerTaper.cc's, the march's scratch DrapedLayerStore.cc's.
#include "Deposit.h"

#include "BoxBits.h"
#include "FootLimits.h"
#include "RadixQueue.h"
#include "TreeOrder.h"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <tbb/task_group.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <utility>
#include <vector>

namespace snow::_internal {

namespace {

/// The first-order fast-marching update: the u solving sum over the axes of max(u - a_k, 0)^2 = dx^2
/// for the smaller neighbour values a_k along each axis.
inline double eikonalUpdate(double a[3], double dx)
{
    {  // sorted by minima and maxima: std::sort's branches on the march's values were mispredicted
        const double lo = std::min(a[0], a[1]), hi = std::max(a[0], a[1]), z = a[2];
        a[0] = std::min(lo, z);
        a[1] = std::max(lo, std::min(hi, z));
        a[2] = std::max(hi, z);
    }
    double u = a[0] + dx;
    if (u <= a[1]) return u;
    u = 0.5 * (a[0] + a[1] + std::sqrt(std::max(2.0 * dx * dx - (a[0] - a[1]) * (a[0] - a[1]), 0.0)));
    if (u <= a[2]) return u;
    const double sum = a[0] + a[1] + a[2], squares = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
    return (sum + std::sqrt(std::max(sum * sum - 3.0 * (squares - dx * dx), 0.0))) / 3.0;
}

} // namespace

DrapedLayer::DrapedLayer(const openvdb::FloatGrid& surface, const openvdb::FloatGrid& solid,
                         const openvdb::Vec3d& surfacePoint, double widest, double angleOfRepose, double maxHeight,
                         ScratchLayout taperLayout)
    : mSurface(surface), mSolid(solid), mDx(surface.voxelSize()[0]), mBand(surface.background()),
      mMaxHeight(std::clamp(maxHeight, 0.0, double(surface.background()) - 2.0 * surface.voxelSize()[0]))
{
    if (mMaxHeight <= 0.0) return;
    // Voxels are lowered from the re-initialization's reach under the zero crossing (depth) to the
    // layer's height plus that reach above it (reach): the new surface's band. The new crossing lies
    // above the old, so deeper voxels lie deeper still under it: lowering them would move no crossing
    // and the re-initialization reads no further. (Lowered down to the reach as well, a Figure 10
    // layer wrote 1.3 times as many voxels and its deposits took 1.2 times as long; the fidelity
    // scenes' kept snow is the same within a point.) Further out in the air, plan() marches the
    // distance from the lowered ones (marchAirAbove). Lowered by the layer's height too, air far above
    // a curved surface sank faster than the surface under it rose, until it formed pockets of snow in
    // mid-air.
    const float reach = mReach = float(mMaxHeight + kReinitReachVoxels * mDx);
    const float depth = float(kReinitReachVoxels * mDx);
    mSurfacePoint = surfacePoint;
    mWidest = widest;
    // Every voxel the layer can touch has d < widest: the flood's, the Dijkstra's and the fast march's
    // bookkeeping live in a dense block round x_s (two voxels more for the neighbours read), and phi_D
    // and phi_S are read through windows on a block a few voxels wider (feet, gradients), where a
    // sparse grid's accessors cost most of a layer's time.
    mBox = Box(openvdb::Coord::floor((surfacePoint - openvdb::Vec3d(widest)) / mDx) - openvdb::Coord(2),
               openvdb::Coord::floor((surfacePoint + openvdb::Vec3d(widest)) / mDx) + openvdb::Coord(3));
    const Box window(mBox.lo - openvdb::Coord(kWindowMargin), mBox.lo + mBox.dim + openvdb::Coord(kWindowMargin - 1));
    mPhi = Window(surface, window);
    mObjects = Window(solid, window);
    auto phi = mPhi.reader(surface);
    auto objects = mObjects.reader(solid);
    auto gradient = [](auto& acc, const openvdb::Coord& ijk) {  // central differences, in voxels
        return openvdb::Vec3d(acc.getValue(ijk.offsetBy(1, 0, 0)) - acc.getValue(ijk.offsetBy(-1, 0, 0)),
                              acc.getValue(ijk.offsetBy(0, 1, 0)) - acc.getValue(ijk.offsetBy(0, -1, 0)),
                              acc.getValue(ijk.offsetBy(0, 0, 1)) - acc.getValue(ijk.offsetBy(0, 0, -1)));
    };
    // A voxel's layer is that of its foot, the nearest point of phi_D's zero crossing: its distance
    // from x_s and the slope there. Read at the voxel itself, a slope off the surface (above the rim
    // of an earlier layer, say) tilted with every step of it, and neighbouring voxels were lowered by
    // amounts a voxel apart, which the next layer's slopes read again.
    struct Foot { double distance, stable, slack; };
    /// A chunk of the flood's voxels (phi_D there) and, once a task has taken them, their feet.
    struct FloodChunk
    {
        std::vector<openvdb::Coord> ijk;
        std::vector<float> old;
        std::vector<Foot> feet;
        std::size_t stable = 0;  ///< of the feet, those with a stable height
    };
    constexpr std::size_t kFloodChunk = 512;
    const FootLimits limits(angleOfRepose, kRimMarginDeg);
    // A foot in three steps, each a chain of square roots and divisions: where it lies (false: no
    // gradient to follow), the slope there, and what that slope allows.
    const Foot kNoFoot{1e30, 0.0, 0.0};
    auto footPoint = [&](auto& phi, const openvdb::Coord& ijk, float old, openvdb::Vec3d& foot) {
        const openvdb::Vec3d g = gradient(phi, ijk);
        const double len = g.length();
        if (len < 1e-9) return false;
        foot = ijk.asVec3d() - g / len * (double(old) / mDx);  // index space
        return true;
    };
    auto footWithSlope = [&](const openvdb::Vec3d& foot, const openvdb::Vec3d& slope) {
        const double l = slope.length();
        if (l < 1e-9) return kNoFoot;
        const auto [stable, slack] = limits.at(slope.z() / l);
        return Foot{(foot * mDx - surfacePoint).length(), stable, slack};
    };
    auto footOf = [&](auto& phi, const openvdb::Coord& ijk, float old) {
        openvdb::Vec3d foot;
        return footPoint(phi, ijk, old, foot) ? footWithSlope(foot, centralSlope(phi, foot)) : kNoFoot;
    };

    // Bits, not a byte a voxel: the box is a widest radius each way (33 million voxels on average for
    // a 0.4 m layer on the 512^3 bunny) and the flood reaches only a shell of it.
    mFlooded = BoxBits(mBox.dim[0], mBox.dim[1], mBox.dim[2]);
    mOpenAbove = BoxBits(mBox.dim[0], mBox.dim[1], mBox.dim[2]);
    auto local = [&](const openvdb::Coord& ijk) { return ijk - mBox.lo; };

    struct Under { openvdb::Coord ijk; float old; Foot foot; };
    // The objects' voxels under the new snow, so phi_D stays a distance through the old surface (left
    // as they were, the object's skin stayed near zero under the snow, and OpenVDB's volume measure
    // counted it as surface): those within the depth whose nearest face (read off phi_S) lies against
    // a free voxel of the layer. The voxels of a wall nearer its other face keep their values: the
    // layer never comes out on that face. Candidates: within ceil(reach / dx) voxels (any of the 26
    // directions, a box dilation done axis by axis on bits, BoxBits.h) of a free voxel of the layer.
    std::vector<Under> under;
    auto findUnder = [&] {
        const int grow = int(std::ceil(reach / mDx));
        const BoxBits candidates = mFlooded.dilated(grow);
        // Tested in parallel, then put in the sparse tree's order (that of the dilated mask this replaced),
        // so the sums over mVoxels come out as they did.
        tbb::enumerable_thread_specific<std::vector<Under>> found;
        auto readers = [&] { return std::make_pair(mPhi.reader(surface), mObjects.reader(solid)); };
        // A voxel of the objects among the candidates.
        auto testUnder = [&](auto& task, const openvdb::Coord& ijk) {
            auto& [phiAcc, obj] = task;
            auto isObject = [&](const openvdb::Coord& c) { return obj.getValue(c) <= 0.0f; };
            const double d = (ijk.asVec3d() * mDx - surfacePoint).length();
            if (d >= widest) return;
            const float old = phiAcc.getValue(ijk);
            if (old < -depth) return;
            const openvdb::Vec3d outward = gradient(obj, ijk);
            if (outward.length() < 1e-9) return;
            const openvdb::Vec3d n = outward / outward.length();
            const double depth = -double(obj.getValue(ijk)) / mDx;
            bool beneath = false;  // the first free voxel past the nearest face, along the normal, is the layer's
            for (double past = 0.5; past <= 2.0 && !beneath; past += 0.5) {
                const openvdb::Coord q = openvdb::Coord::round(ijk.asVec3d() + n * (depth + past));
                if (isObject(q)) continue;
                if (mBox.contains(q)) {
                    const openvdb::Coord l = local(q);
                    beneath = mFlooded.test(l[0], l[1], l[2]);
                }
                break;
            }
            if (!beneath) return;
            const Foot foot = footOf(phiAcc, ijk, old);
            if (foot.stable > 0.0) found.local().push_back({ijk, old, foot});
        };
        candidates.forEachWord(readers, [&](auto& task, int x, int y, int w, std::uint64_t bits) {
            // The objects' voxels among them first, a z-run of phi_S's window at a time: most candidates
            // are free (86% on Figure 11's layers), and looked at one by one they took most of this
            // search's time.
            const int first = w * 64, last = std::min(first + 63, mBox.dim[2] - 1);
            std::uint64_t inside = 0;
            openvdb::Coord at = mBox.lo.offsetBy(x, y, 0);
            for (int z = first, run; z <= last; z += run) {
                at[2] = mBox.lo[2] + z;
                run = std::min(8 - (at[2] & 7), last + 1 - z);
                if (!((bits >> (z - first)) & ((std::uint64_t(1) << run) - 1))) continue;
                const float* values = mObjects.valueAt(at);
                for (int i = 0; i < run; ++i) inside |= std::uint64_t(values[i] <= 0.0f) << (z - first + i);
            }
            for (bits &= inside; bits; bits &= bits - 1) testUnder(task, mBox.lo.offsetBy(x, y, first + __builtin_ctzll(bits)));
        });
        for (const auto& some : found) under.insert(under.end(), some.begin(), some.end());
    };

    // The free voxels near the surface joined to x_s through such voxels (never through the air, so
    // never to another surface across a gap), breadth first. A voxel is looked at once, when first
    // reached (the order of first visits is what fixes the order of the sums in measure()), and only
    // those that take part are queued: the queue is the list. (Queued first and looked at when taken
    // out, the voxels round the layer, three in four of those queued, took 12 bytes each: 48 MB for a
    // 512^3 layer.) The list is kept in chunks, and each chunk's feet are taken by a task as soon as
    // the flood has filled it (each voxel's foot is its own): the flood is serial, and the feet
    // waited for it while the other threads had nothing to do.
    std::deque<FloodChunk> flooded;
    flooded.emplace_back();
    tbb::task_group feetTasks;
    // A chunk's feet step by step, each step over the whole chunk: one voxel's steps wait on each
    // other's square roots and divisions, the chunk's voxels do not, and the processor overlaps them.
    // (Voxel by voxel, the feet's time went mostly to waiting on those chains.) Each foot is computed as
    // footOf() computes it.
    auto takeFeet = [&](FloodChunk& filled) {
        feetTasks.run([this, &surface, &footPoint, &footWithSlope, &kNoFoot, chunk = &filled] {
            auto acc = mPhi.reader(surface);
            const std::size_t n = chunk->ijk.size();
            openvdb::Vec3d at[kFloodChunk], slope[kFloodChunk];
            bool found[kFloodChunk];
            for (std::size_t i = 0; i < n; ++i) found[i] = footPoint(acc, chunk->ijk[i], chunk->old[i], at[i]);
            for (std::size_t i = 0; i < n; ++i) {
                if (found[i]) slope[i] = centralSlope(acc, at[i]);
            }
            chunk->feet.resize(n);
            for (std::size_t i = 0; i < n; ++i) {
                chunk->feet[i] = found[i] ? footWithSlope(at[i], slope[i]) : kNoFoot;
                chunk->stable += chunk->feet[i].stable > 0.0;
            }
        });
    };
    // Bits found by word and bit through pointers held here, a neighbour's a stride away: the flood
    // is a chain of dependent loads, and through the BoxBits (which the chunks' growth might have
    // moved, for all the compiler knows) each test reloaded its index's terms and computed it anew.
    BoxBits queuedBits(mBox.dim[0], mBox.dim[1], mBox.dim[2]);
    std::uint64_t* const queued = queuedBits.words();
    std::uint64_t* const taken = mFlooded.words();
    std::uint64_t* const openAbove = mOpenAbove.words();
    auto visit = [&](const openvdb::Coord& ijk, std::size_t word, int bit) __attribute__((always_inline)) {
        const std::uint64_t mask = std::uint64_t(1) << bit;
        if (queued[word] & mask) return;
        queued[word] |= mask;
        const double d = (ijk.asVec3d() * mDx - surfacePoint).length();
        if (d >= widest) return;
        const float old = phi.getValue(ijk);
        if (old < -depth || objects.getValue(ijk) <= 0.0f) return;
        if (old > reach) {  // free air past the reach: where plan()'s march may go (marchAirAbove)
            openAbove[word] |= mask;
            return;
        }
        taken[word] |= mask;
        if (flooded.back().ijk.size() == kFloodChunk) {
            takeFeet(flooded.back());
            flooded.emplace_back();  // a deque's elements stay where they are: the tasks keep theirs
        }
        FloodChunk& last = flooded.back();
        if (last.ijk.empty()) last.ijk.reserve(kFloodChunk), last.old.reserve(kFloodChunk);
        last.ijk.push_back(ijk);
        last.old.push_back(old);
    };
    // Isolated: a thread waiting for the feet runs no other layer meanwhile, which would hold this one
    // up.
    tbb::this_task_arena::isolate([&] {
        auto at = [&](const openvdb::Coord& ijk) {
            const openvdb::Coord l = local(ijk);
            return std::make_pair(mFlooded.wordOf(l[0], l[1], l[2]), l[2] & 63);
        };
        const openvdb::Coord base = openvdb::Coord::floor(surfacePoint / mDx);
        for (int i = 0; i < 8; ++i) {
            const openvdb::Coord ijk = base.offsetBy(i & 1, (i >> 1) & 1, (i >> 2) & 1);
            const auto [word, bit] = at(ijk);
            visit(ijk, word, bit);
        }
        // A flooded voxel has d < widest: its neighbours lie inside the box's two-voxel margin.
        const std::size_t strideX = mFlooded.stride(0), strideY = mFlooded.stride(1);
        for (std::size_t c = 0; c < flooded.size(); ++c) {
            // The last chunk grows while it is read; visit() may add a chunk, never move one.
            for (std::size_t next = 0; next < flooded[c].ijk.size(); ++next) {
                const openvdb::Coord ijk = flooded[c].ijk[next];
                const auto [word, bit] = at(ijk);
                visit(ijk.offsetBy(-1, 0, 0), word - strideX, bit);
                visit(ijk.offsetBy(1, 0, 0), word + strideX, bit);
                visit(ijk.offsetBy(0, -1, 0), word - strideY, bit);
                visit(ijk.offsetBy(0, 1, 0), word + strideY, bit);
                visit(ijk.offsetBy(0, 0, -1), bit > 0 ? word : word - 1, (bit + 63) & 63);
                visit(ijk.offsetBy(0, 0, 1), bit < 63 ? word : word + 1, (bit + 1) & 63);
            }
        }
        takeFeet(flooded.back());
        findUnder();  // while the last feet are taken
        feetTasks.wait();
    });
    const std::vector<std::size_t> order = treeOrder(under, [](const Under& u) { return u.ijk; });
    // The free voxels first, in the flood's order, then the objects' under them in the tree's: sized
    // once (grown by doubling, the two lists took up to twice their size at a layer's peak), and the
    // flood's chunks copied into them side by side, each at its place (one by one, 0.70 s of Figure 10's
    // 25 frames).
    std::vector<std::size_t> stableBefore(flooded.size() + 1, 0), rimsBefore(flooded.size() + 1, 0);
    for (std::size_t c = 0; c < flooded.size(); ++c) {
        stableBefore[c + 1] = stableBefore[c] + flooded[c].stable;
        rimsBefore[c + 1] = rimsBefore[c] + flooded[c].ijk.size() - flooded[c].stable;
    }
    mVoxels.reserve(stableBefore.back() + under.size());
    mVoxels.resize(stableBefore.back());
    std::vector<openvdb::Coord> rims(rimsBefore.back());  // voxels near the surface whose foot is past the limit
    tbb::this_task_arena::isolate([&] {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, flooded.size(), 4), [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t c = r.begin(); c != r.end(); ++c) {
                FloodChunk& chunk = flooded[c];
                Voxel* voxel = mVoxels.data() + stableBefore[c];
                openvdb::Coord* rim = rims.data() + rimsBefore[c];
                for (std::size_t i = 0; i < chunk.ijk.size(); ++i) {
                    const Foot& foot = chunk.feet[i];
                    if (foot.stable > 0.0) {
                        *voxel++ = {chunk.ijk[i], chunk.old[i], float(foot.distance), float(foot.stable), float(foot.slack)};
                    } else {
                        *rim++ = chunk.ijk[i];
                    }
                }
                chunk = FloodChunk();  // done with: free it now
            }
        });
    });
    for (const std::size_t i : order) {
        const Under& u = under[i];
        mVoxels.push_back({u.ijk, u.old, float(u.foot.distance), float(u.foot.stable), float(u.foot.slack)});
    }
    taperAtRims(rims, taperLayout);
}

openvdb::CoordBBox DrapedLayer::reads() const
{
    if (mMaxHeight <= 0.0) return openvdb::CoordBBox();  // the constructor read nothing
    // A foot lies at most |phi| <= band from its voxel, and centralSlope() reads from a voxel below its
    // cell to two above.
    const int past = std::max(kWindowMargin, int(std::ceil(double(mBand) / mDx)) + 3);
    return openvdb::CoordBBox(mBox.lo - openvdb::Coord(past), mBox.lo + mBox.dim - openvdb::Coord(1) + openvdb::Coord(past));
}

template<typename Body>
void DrapedLayer::forEachLowered(std::size_t begin, std::size_t end, double radius, double alpha, double height,
                                 Body&& body) const
{
    const ShapeFunction unit{radius, 1.0, alpha};
    height = std::min(height, mMaxHeight);  // taperAtRims() leaves rim values past it inexact
    for (std::size_t i = begin; i != end; ++i) {
        const Voxel& v = mVoxels[i];
        if (double(v.distance) >= radius) continue;
        const double lowered = double(v.old) - std::min({height, double(v.stable) * radius, double(v.rim)}) * unit(v.distance);
        if (lowered < double(v.old)) body(v, float(std::max(lowered, -double(mBand))));
    }
}

template<typename Body>
void DrapedLayer::forEachChunk(Body&& body) const
{
    const std::size_t chunks = chunkCount();
    tbb::this_task_arena::isolate([&] {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, chunks, 1), [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t c = r.begin(); c != r.end(); ++c) {
                body(c, c * kMeasureChunk, std::min(mVoxels.size(), (c + 1) * kMeasureChunk));
            }
        });
    });
}

double DrapedLayer::measure(double radius, double alpha, double height) const
{
    // In parallel by fixed chunks of the voxels, their sums added in order: the same sum on any number
    // of threads (and, for a layer of one chunk, the serial sum). Serial, a layer's two or three
    // measures took a tenth of its time on one thread while the other waited.
    std::vector<double> partial(chunkCount(), 0.0);
    forEachChunk([&](std::size_t c, std::size_t begin, std::size_t end) {
        double sum = 0.0;  // summed here, stored once: neighbouring chunks share a cache line
        forEachLowered(begin, end, radius, alpha, height, [&](const Voxel& v, float updated) {
            sum += insideGain(v.old, updated, mDx);
        });
        partial[c] = sum;
    });
    double added = 0.0;
    for (const double sum : partial) added += sum;
    return added * mDx * mDx * mDx;
}

template<typename Store>
void DrapedLayer::marchAirAbove(DepositPlan& plan, Store& written) const
{
    // Fast marching (|grad phi| = 1, first-order upwind updates) outwards from the lowered voxels
    // through the free voxels past the reach, as far as the band: what was left alone there would
    // have jumped by the layer's height just above the new surface, and where layers piled up past the
    // band's width the band had no voxels above the snow at all (OpenVDB's volume measure, which
    // weighs the gradient at the crossing, then counted two or three times the snow).
    //
    // Every voxel the march reaches has d < widest, so it and its six neighbours lie in the box. The
    // frontier is a radix heap (RadixQueue.h) of box indices by value, not a binary heap by value and
    // index (a fifth of the march's time): the march ends where no update lowers a voxel any more, and
    // that state does not depend on the order of the updates (an update takes only neighbours below
    // the value it gives, so what each voxel ends with follows from those below it; the digests of
    // Figures 9-12 came out the same). The queue takes keys of 0 or more: the upwind values are clamped
    // at 0 anyway.
    auto phi = mPhi.reader(mSurface);
    auto objects = mObjects.reader(mSolid);
    auto coordOf = [&](std::size_t i) {
        const std::size_t yz = std::size_t(mBox.dim[1]) * std::size_t(mBox.dim[2]);
        return mBox.lo.offsetBy(int(i / yz), int(i % yz / std::size_t(mBox.dim[2])), int(i % std::size_t(mBox.dim[2])));
    };
    // A voxel is looked at from each of its neighbours: its phi_D and whether it is open are read once
    // and kept (Written's flags).
    auto value = [&](std::size_t s, const openvdb::Coord& ijk) __attribute__((always_inline)) {
        std::uint8_t& f = written.flags(s);
        if (!(f & (Written::kWritten | Written::kLoaded))) {
            written.value(s) = phi.getValue(ijk);
            f |= Written::kLoaded;
        }
        return written.value(s);
    };
    // Where the march may go: free air past the reach (phi_D as it was: the voxels plan() lowered lie
    // within it), inside the widest radius.
    auto open = [&](std::size_t s, const openvdb::Coord& n) __attribute__((always_inline)) {
        std::uint8_t& f = written.flags(s);
        if (!(f & Written::kOpenKnown)) {
            const bool air = !(f & Written::kWritten) && value(s, n) > mReach &&
                             (n.asVec3d() * mDx - mSurfacePoint).length() < mWidest && objects.getValue(n) > 0.0f;
            f |= air ? Written::kOpenKnown | Written::kOpen : Written::kOpenKnown;
        }
        return bool(f & Written::kOpen);
    };
    // Only the lowered voxels next to such air start the march: the others, deep in the layer, are
    // never updated and update nothing (queued, they cost a heap's push and pop each). The flood has
    // looked at every neighbour of its voxels and kept those that are such air (mOpenAbove: nothing is
    // written there yet), so for them the test is six bits; the objects' voxels under the layer are
    // tested one neighbour at a time. (Tested so for all, the edges took a fifth of Figure 10's march.)
    RadixQueue queue;
    for (const auto& [ijk, v] : plan.writes) {
        const openvdb::Coord l = ijk - mBox.lo;
        if (mFlooded.test(l[0], l[1], l[2])) {
            // A flooded voxel lies inside the box's two-voxel margin: its neighbours lie in the box.
            if (mOpenAbove.test(l[0] - 1, l[1], l[2]) || mOpenAbove.test(l[0] + 1, l[1], l[2]) ||
                mOpenAbove.test(l[0], l[1] - 1, l[2]) || mOpenAbove.test(l[0], l[1] + 1, l[2]) ||
                mOpenAbove.test(l[0], l[1], l[2] - 1) || mOpenAbove.test(l[0], l[1], l[2] + 1)) {
                queue.push(std::max(v, 0.0f), mBox.at(ijk));
            }
            continue;
        }
        bool edge = false;
        const std::size_t here = written.slot(ijk);
        for (int axis = 0; axis < 3 && !edge; ++axis) {
            for (int side = -1; side <= 1 && !edge; side += 2) {
                openvdb::Coord n = ijk;
                n[axis] += side;
                edge = open(written.step(here, ijk, axis, side), n);
            }
        }
        if (edge) queue.push(std::max(v, 0.0f), mBox.at(ijk));
    }
    const float band = 0.999f * mBand;
    std::vector<openvdb::Coord> air;
    while (!queue.empty()) {
        const auto [v, at] = queue.pop();
        const openvdb::Coord ijk = coordOf(at);
        const std::size_t here = written.slot(ijk);
        if (v > std::max(value(here, ijk), 0.0f)) continue;  // superseded
        for (int axis = 0; axis < 3; ++axis) {
            for (int side = -1; side <= 1; side += 2) {
                openvdb::Coord n = ijk;
                n[axis] += side;
                const std::size_t s = written.step(here, ijk, axis, side);
                if (!open(s, n)) continue;
                double upwind[3];
                for (int a = 0; a < 3; ++a) {
                    openvdb::Coord lo = n, hi = n;
                    lo[a] -= 1;
                    hi[a] += 1;
                    // A neighbour inside the snow puts the crossing between it and n: n is at most a
                    // voxel out, never inside (a negative upwind value grew a lip of snow into the air
                    // past a ground's edge).
                    upwind[a] = std::max(std::min(value(written.step(s, n, a, -1), lo), value(written.step(s, n, a, 1), hi)), 0.0f);
                }
                const float u = float(eikonalUpdate(upwind, mDx));
                if (u >= std::min(written.value(s), band)) continue;  // open() loaded it
                std::uint8_t& f = written.flags(s);
                if (!(f & Written::kWritten)) air.push_back(n);
                f |= Written::kWritten;
                written.value(s) = u;
                queue.push(u, mBox.at(n));
            }
        }
    }
    plan.writes.reserve(plan.writes.size() + air.size());  // exactly, as planWith()
    for (const openvdb::Coord& ijk : air) plan.writes.emplace_back(ijk, written.value(written.slot(ijk)));
}

DepositPlan DrapedLayer::plan(double radius, double alpha, double height, ScratchLayout layout) const
{
    return byBlocks(layout, mBox.size()) ? planWith<WrittenByBlocks>(radius, alpha, height)
                                         : planWith<WrittenByLines>(radius, alpha, height);
}

template<typename Store>
DepositPlan DrapedLayer::planWith(double radius, double alpha, double height) const
{
    DepositPlan plan;
    // In parallel by measure()'s chunks: each chunk's lowered voxels counted, then written at their
    // place in the flood's order (sized exactly: a plan's writes wait for their round); the volume
    // summed in that order afterwards, so it is the serial sum.
    const std::size_t chunks = chunkCount();
    std::vector<std::size_t> start(chunks + 1, 0);
    Store written(mBox);
    forEachChunk([&](std::size_t c, std::size_t begin, std::size_t end) {
        std::size_t count = 0;
        forEachLowered(begin, end, radius, alpha, height, [&](const Voxel&, float) { ++count; });
        start[c + 1] = count;
    });
    for (std::size_t c = 0; c < chunks; ++c) start[c + 1] += start[c];
    plan.writes.resize(start[chunks]);
    std::vector<double> gained(start[chunks]);  // each write's change of the inside fraction
    forEachChunk([&](std::size_t c, std::size_t begin, std::size_t end) {
        std::size_t at = start[c];
        forEachLowered(begin, end, radius, alpha, height, [&](const Voxel& v, float updated) {
            gained[at] = insideGain(v.old, updated, mDx);
            plan.writes[at++] = {v.ijk, updated};
            const std::size_t s = written.slot(v.ijk);  // each voxel's own: no two tasks share one
            written.flags(s) = Written::kWritten;
            written.value(s) = updated;
        });
    });
    for (const double g : gained) plan.added += g;
    marchAirAbove(plan, written);
    plan.added *= mDx * mDx * mDx;
    return plan;
}

} // namespace snow::_internal
