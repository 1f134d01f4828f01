#include "snow/Buildup.h"

#include "CollisionField.h"
#include "Deposit.h"
#include "DepositRounds.h"
#include "DepositRule.h"
#include "LeafBackup.h"
#include "PackageTracer.h"
#include "RunningCall.h"
#include "SurfacePath.h"

#include "snow/AngleOfRepose.h"
#include "snow/Error.h"
#include "snow/Measure.h"
#include "snow/SettingsSchema.h"

#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>

#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <limits>
#include <mutex>
#include <string>
#include <vector>

namespace snow {

namespace {

using openvdb::Vec3d;
using namespace _internal;

// Remainders below a quarter voxel are not traced: their shapes would be far thinner than a voxel. At a
// whole voxel, packages only a few voxels across dropped ~9% of their snow this way; at a quarter, ~2%.
constexpr double kDefaultMinVoxels = 0.25;

// phi_D up to this size is copied afresh after a frame run on it (see runFrameOn's end): Figure 10's is
// about 5 MB, the 512^3 bunny's 107 MB.
constexpr std::size_t kCompactedSurfaceBytes = std::size_t(64) << 20;

// The share of the wind cells (and faces) whose solid classification may change before the wind is
// solved again. Figure 12 (64^3 cells, 10 frames of 3 cm) changes 0.03-0.7% a frame and re-solved in every
// frame; at 1% it re-solves in frames 1, 4, 6 and 8 and its wind stage takes 0.56x the time, while the mean
// windward/leeward depth ratio stays 1.675 (1.676 re-solving every frame, 1.682 with another seed) and
// the depth map differs by 0.036 m on average, half what another seed changes (0.072 m).
constexpr double kWindResolveShare = 0.01;

// The share of phi_D's voxels the re-initializations may change before the collision field is built
// again within a frame. The default rule's batches on the paper scenes change 16-46% each (Figures 10
// and 11 run one batch a frame); the paper's rule's batches of small deposits 5-6% on Figure 10 and far
// less on a slab with 10-voxel packages.
constexpr double kCollisionRefreshShare = 0.02;

class Stopwatch
{
public:
    double lap()
    {
        const auto now = std::chrono::steady_clock::now();
        const double s = std::chrono::duration<double>(now - mStart).count();
        mStart = now;
        return s;
    }

private:
    std::chrono::steady_clock::time_point mStart = std::chrono::steady_clock::now();
};

/// World-space box of a grid's active voxel centres.
openvdb::BBoxd activeWorldBox(const openvdb::FloatGrid& grid)
{
    const openvdb::CoordBBox box = grid.evalActiveVoxelBoundingBox();
    return openvdb::BBoxd(grid.indexToWorld(box.min()), grid.indexToWorld(box.max()));
}

/// World-space box of the voxels inside a level set (phi < 0), half a voxel wider than their centres:
/// the objects' own extent, without the narrow band around them (up to r + 2 voxels each side, where
/// snow emitted would fall past the objects' edges).
openvdb::BBoxd insideWorldBox(const openvdb::FloatGrid& grid)
{
    // By leaves in parallel, a leaf skipped once the box holds it whole: voxel by voxel on one thread
    // this took 34 ms of each Figure 11 frame (294^3, 0.86 s of its 25 frames).
    openvdb::tree::LeafManager<const openvdb::FloatTree> leaves(grid.tree());
    openvdb::CoordBBox box = tbb::parallel_reduce(
        leaves.leafRange(), openvdb::CoordBBox(),
        [](const auto& range, openvdb::CoordBBox inside) {
            for (auto leaf = range.begin(); leaf; ++leaf) {
                if (inside.isInside(leaf->getNodeBoundingBox())) continue;  // never, while the box is empty
                for (auto it = leaf->cbeginValueOn(); it; ++it) {
                    if (*it < 0.0f) inside.expand(it.getCoord());
                }
            }
            return inside;
        },
        [](openvdb::CoordBBox a, const openvdb::CoordBBox& b) {
            a.expand(b);
            return a;
        });
    // Active tiles above the leaves (none in a scan-converted level set; a grid from a file may have some).
    auto tiles = grid.tree().cbeginValueOn();
    tiles.setMaxDepth(openvdb::FloatTree::ValueOnCIter::LEAF_DEPTH - 1);
    for (; tiles; ++tiles) {
        if (*tiles < 0.0f) box.expand(tiles.getBoundingBox());
    }
    if (box.empty()) return activeWorldBox(grid);
    const double half = 0.5 * grid.voxelSize()[0];
    return openvdb::BBoxd(grid.indexToWorld(box.min()) - Vec3d(half), grid.indexToWorld(box.max()) + Vec3d(half));
}

/// @a count points uniformly at random over the patch at (@a x0, @a y0) of @a sx x @a sy: the paper's
/// emission.
std::vector<openvdb::Vec2d> uniformPoints(std::int64_t count, double x0, double y0, double sx, double sy,
                                          Random& random)
{
    std::vector<openvdb::Vec2d> points(static_cast<std::size_t>(count));
    for (openvdb::Vec2d& p : points) {
        const double x = x0 + random.uniform() * sx;
        p = openvdb::Vec2d(x, y0 + random.uniform() * sy);
    }
    return points;
}

/// @a count points over the patch, one in each of @a count cells, chosen at random, of a grid about as
/// fine as the count, each at a random place in its cell; in random order, so a batch is spread over the
/// whole patch as before. A package stands for some 10^5 flakes, whose fall is even at the package's
/// scale; placed independently (uniformPoints), packages land in Poisson clumps: with 5 cm packages in
/// a 1 cm frame only ~19 land on a square metre, 0.6 on a deposit's 20 cm-wide domain, and a thin first
/// layer came out as islands with wide bare gaps. The default rule (DepositDomain::Hold) emits this way.
std::vector<openvdb::Vec2d> jitteredPoints(std::int64_t count, double x0, double y0, double sx, double sy,
                                           Random& random)
{
    const double aspect = sx > 0.0 && sy > 0.0 ? sx / sy : 1.0;  // a patch of no width: one row or column
    const std::int64_t nx = std::clamp<std::int64_t>(std::llround(std::sqrt(double(count) * aspect)), 1,
                                                     std::max<std::int64_t>(count, 1));
    const std::int64_t ny = std::max<std::int64_t>(1, (count + nx - 1) / nx);
    std::vector<std::int64_t> cells(std::size_t(nx * ny));
    for (std::size_t i = 0; i < cells.size(); ++i) cells[i] = std::int64_t(i);
    for (std::size_t i = cells.size(); i > 1; --i) std::swap(cells[i - 1], cells[random.next() % i]);  // Fisher-Yates
    std::vector<openvdb::Vec2d> points(static_cast<std::size_t>(count));
    const double cx = sx / double(nx), cy = sy / double(ny);
    for (std::size_t i = 0; i < points.size(); ++i) {
        const double x = x0 + (double(cells[i] % nx) + random.uniform()) * cx;
        points[i] = openvdb::Vec2d(x, y0 + (double(cells[i] / nx) + random.uniform()) * cy);
    }
    return points;
}

/// The package volume the settings emit.
double packageVolume(const BuildupSettings& s) { return 4.0 / 3.0 * M_PI * std::pow(s.radius, 3); }

/// One frame's run: what the deposit rules read, the statistics, and the packages still to trace.
struct FrameRun : DepositRun
{
    FrameStats stats;
    std::deque<Package> queue;
    LeafBackup* backup = nullptr;  ///< keeps each leaf of phi_D before it is first written (null: a copy)
    std::int64_t layers = 0;       ///< of stats.deposits, draped layers
    double lastLayerShare = 0.0;   ///< the last frame's layers per deposit (Simulation::mLayerShare)
};

std::vector<TraceOutcome> traceBatch(std::vector<Package>& batch, const TraceContext& context,
                                     Interrupter* interrupter)
{
    std::vector<TraceOutcome> outcomes(batch.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, batch.size(), 1),
        [&](const tbb::blocked_range<std::size_t>& range) {
            SurfaceProbe probe(*context.surface, context.coarse);
            for (std::size_t i = range.begin(); i != range.end(); ++i) {
                if (interrupter && interrupter->canceled()) return;
                outcomes[i] = tracePackage(batch[i], context, probe);
            }
        });
    throwIfCanceled(interrupter);
    return outcomes;
}

/// One deposit of a batch: its traced site, and the plan made for it with the voxels that plan read.
struct ScheduledDeposit
{
    std::size_t index = 0;      ///< in the batch
    DepositSite traced;         ///< where its trace came to rest
    DepositSite site;           ///< the rule's (planPackage() may move it)
    DepositPlan plan;
    openvdb::CoordBBox reads;   ///< of phi_D, planning it
    openvdb::Vec3d lowest{0.0}; ///< where its remainder starts
    std::int64_t crossings = 0; ///< audit: its remainder's way there crossed phi_S
};

/// Where a deposit's remainder starts: on the raised surface above the site (reached along the normal,
/// through the new snow only), then walked along that surface towards the rule's lowest point, a domain
/// radius away. Never put at that point directly: it can lie past a thin wall, and lifted from there
/// along the normal it came out on the wall's other face.
openvdb::Vec3d remainderStart(const FrameRun& run, const DepositSite& site, PathAudit& audit)
{
    SurfaceProbe raised(run.surface, run.context.coarse), solid(*run.context.solid);
    Vec3d x = marchToSurface(raised, site.surfacePoint, site.normal, solid, run.context.voxelSize);
    audit(site.surfacePoint, x);
    Vec3d n;
    if (raised.value(x) < 0.0 || !raised.closestPoint(x, n)) return x;  // stopped at an object: it digs out
    walkOnSurface(raised, x, n, site.lowest - site.centre, site.radius, run.context.voxelSize, audit);
    return x;
}

/// Whether the deposits so far (this frame's, else the last frame's) draped layers often enough that
/// any deposit is expected to (kLayersLikelyShare).
bool layersLikely(const FrameRun& run)
{
    const double share = run.stats.deposits > 0 ? double(run.layers) / double(run.stats.deposits) : run.lastLayerShare;
    return share > kLayersLikelyShare;
}

/// What a buffer of deposits changed, for the re-initialization: the voxels written by deposits of F_s
/// and those written by draped layers, which are re-initialized further from the crossing (see
/// kLayerReinit).
struct ChangedVoxels
{
    explicit ChangedVoxels(const openvdb::FloatGrid& surface) : deposits(false), layers(false)
    {
        deposits.setTransform(surface.transform().copy());
        layers.setTransform(surface.transform().copy());
    }

    /// Emptied for the next buffer, their upper nodes kept for it: cleared, each buffer made them again
    /// (zeroed tables of pointers, 256 kB the topmost), and on the slab scene their zeroing and page
    /// faults took a twentieth of the frames.
    void empty()
    {
        for (openvdb::MaskTree* tree : {&deposits.tree(), &layers.tree()}) {
            std::vector<openvdb::MaskTree::LeafNodeType*> leaves;
            tree->stealNodes(leaves, false, false);
            for (auto* leaf : leaves) delete leaf;
        }
    }

    openvdb::MaskGrid deposits, layers;
};

/// Apply a batch's outcomes as in package order, then queue remainders in package order.
///
/// The deposits are planned in rounds: a few at a time side by side on phi_D as the round found it (reads
/// only), then, in package order, each written and its remainder lifted to the raised surface, up to the
/// first whose plan read a voxel that an earlier one of the round wrote: it and those after it are
/// planned again in the next round. So every plan kept read phi_D exactly as it would have been with
/// the deposits written one by one, and the snow is that of writing them one by one, on any number of
/// threads. A round takes the deposits in order while their expected regions (expectedRegion) are
/// apart. The waves this replaces were scheduled before planning, on regions that had to bound any plan
/// (a deposit's centre may move in by up to its radius: twice its domain round its site): a wave held
/// 1.47 deposits on the Figure 9 sphere, 1.08 on the Figure 10 bunny.
void applyBatch(FrameRun& run, const std::vector<Package>& batch, const std::vector<TraceOutcome>& outcomes,
                ChangedVoxels& changed)
{
    std::vector<ScheduledDeposit> deposits;
    for (std::size_t i = 0; i < batch.size(); ++i) {
        const Package& p = batch[i];
        const TraceOutcome& o = outcomes[i];
        run.stats.reemitted += o.reemitted;
        run.stats.entrained += o.entrained;
        run.stats.skipped += o.skipped;
        run.stats.crossings += o.crossings;
        run.stats.slid += o.slid ? 1 : 0;
        if (o.end != TraceOutcome::End::Deposit) {
            ++run.stats.lost;
            if (o.end == TraceOutcome::End::OutOfSteps) ++run.stats.stuck;
            if (o.end == TraceOutcome::End::Blocked) ++run.stats.blocked;
            run.stats.volumeLost += p.volume;
            continue;
        }
        ScheduledDeposit d;
        d.index = i;
        d.traced = o.site;
        deposits.push_back(std::move(d));
    }
    std::vector<openvdb::CoordBBox> expected(deposits.size());
    std::vector<char> beside(deposits.size());
    const bool layers = layersLikely(run);
    for (std::size_t k = 0; k < deposits.size(); ++k) {
        const Package& p = batch[deposits[k].index];
        expected[k] = expectedRegion(run, p, deposits[k].traced, layers);
        beside[k] = mayPlanBesideOthers(run, p, deposits[k].traced);
    }
    const std::size_t width = speculationWidth();
    std::vector<openvdb::CoordBBox> written;  // by this round's deposits so far
    for (std::size_t next = 0; next < deposits.size();) {
        std::size_t end = next + 1;
        while (beside[next] && end < deposits.size() && end - next < width && beside[end] &&
               std::none_of(expected.begin() + std::ptrdiff_t(next), expected.begin() + std::ptrdiff_t(end),
                            [&](const openvdb::CoordBBox& e) { return e.hasOverlap(expected[end]); })) {
            ++end;
        }
        tbb::parallel_for(next, end, [&](std::size_t k) {
            ScheduledDeposit& d = deposits[k];
            d.site = d.traced;
            d.reads = openvdb::CoordBBox();
            d.plan = planPackage(run, batch[d.index], d.site, d.reads);
        });
        written.clear();
        std::size_t k = next;
        for (; k < end; ++k) {
            ScheduledDeposit& d = deposits[k];
            if (std::any_of(written.begin(), written.end(), [&](const openvdb::CoordBBox& w) { return w.hasOverlap(d.reads); })) {
                break;
            }
            written.push_back(applyPlan(run.surface, d.plan.layer ? changed.layers : changed.deposits, d.plan, run.backup));
            PathAudit audit(run.context.solid, run.context.voxelSize);
            d.lowest = remainderStart(run, d.site, audit);
            d.crossings = audit.crossings();
            d.plan.writes = {};  // done with: free it now
        }
        for (std::size_t m = k; m < end; ++m) deposits[m].plan = DepositPlan();
        run.stats.replanned += std::int64_t(end - k);
        next = k;
    }
    for (const ScheduledDeposit& d : deposits) {
        const Package& p = batch[d.index];
        run.layers += d.plan.layer ? 1 : 0;
        run.stats.crossings += d.crossings;
        const double added = std::min(d.plan.added, p.volume);
        ++run.stats.deposits;
        run.stats.volumeDeposited += d.plan.added;
        const double remainder = p.volume - added;
        if (remainder <= run.minVolume) {
            run.stats.volumeDiscarded += remainder;
            continue;
        }
        Package next;
        next.position = d.lowest;
        next.volume = remainder;
        next.kind = PackageKind::Slide;
        next.id = mixSeed(p.id, std::uint64_t(p.steps));
        next.steps = p.steps;
        next.stalls = p.stalls + (isStall(added, p) ? 1 : 0);
        next.draped = d.plan.layer;
        run.queue.push_back(next);
        ++run.stats.remainders;
    }
}

} // namespace

double Simulation::requiredHalfWidth(double radius, double voxelSize)
{
    // Past the fine band the contact test reads the coarse collision field (CollisionField.h).
    return std::clamp(std::ceil(radius / voxelSize) + 2.0, 3.0, _internal::kFineBandVoxels);
}

std::size_t Simulation::estimateCollisionBytes(const std::vector<Mesh>& meshes, double voxelSize, double radius)
{
    if (!(voxelSize > 0.0) || !(radius > 0.0)) throw InvalidInput("voxel size and radius must be > 0");
    if (std::ceil(radius / voxelSize) + 2.0 <= requiredHalfWidth(radius, voxelSize)) return 0;
    double area = 0.0;
    for (const Mesh& mesh : meshes) area += surfaceArea(mesh);
    const double bytes = _internal::CollisionField::estimateBytes(area, radius, voxelSize);
    return bytes >= double(std::numeric_limits<std::size_t>::max()) ? std::numeric_limits<std::size_t>::max()
                                                                     : std::size_t(bytes);
}

Simulation::Simulation(openvdb::FloatGrid::Ptr solid, const BuildupSettings& settings)
    : mSolid(std::move(solid)), mSettings(settings)
{
    if (!mSolid) throw InvalidInput("the simulation needs a solid level set");
    mSurface = mSolid->deepCopy();
    mSurface->setName("surface");
    checkGrids();
    mSurfaceVolume = levelSetVolume(*mSurface);
}

Simulation::Simulation(openvdb::FloatGrid::Ptr solid, openvdb::FloatGrid::Ptr surface,
                       const BuildupSettings& settings, int frame, double carry,
                       const openvdb::GridPtrVec& windState)
    : mSolid(std::move(solid)), mSurface(std::move(surface)), mSettings(settings), mFrame(frame), mCarry(carry)
{
    if (!mSolid || !mSurface) throw InvalidInput("restoring a simulation needs both a solid and a surface grid");
    if (frame < 0) throw InvalidInput("the frame to restore must be >= 0");
    if (!std::isfinite(carry) || carry < 0.0 || carry >= 1.0) {
        throw InvalidInput("emission carry must lie in [0, 1), got " + std::to_string(carry));
    }
    checkGrids();
    mSurfaceVolume = levelSetVolume(*mSurface);
    if (mSettings.wind.speed > 0.0 && !windState.empty()) {
        mWind = std::make_shared<WindField>(WindField::sceneBounds(*mSolid), mSettings.wind);
        mWind->importState(windState);
    }
}

std::shared_ptr<WindField> Simulation::updatedWind(const openvdb::FloatGrid& surface, FrameStats& stats,
                                                   Interrupter* interrupter) const
{
    if (mSettings.wind.speed <= 0.0) return nullptr;
    auto wind = mWind ? std::make_shared<WindField>(*mWind)
                      : std::make_shared<WindField>(WindField::sceneBounds(*mSolid), mSettings.wind);
    // Re-solved, warm-started from the last field, only once snow has changed which cells and faces are
    // solid by more than kWindResolveShare of the cells.
    wind->classify(surface);
    if (!wind->solved() || wind->unsolvedShare() > kWindResolveShare) {
        stats.wind = wind->solve(interrupter);
        stats.windSolved = true;
    }
    return wind;
}

openvdb::Vec3d Simulation::landingPoint(const openvdb::Vec3d& start, double radius)
{
    const _internal::RunningCall running(*mRunning, "landingPoint()");
    FrameStats ignored;
    mWind = updatedWind(*mSurface, ignored);
    TraceContext context;
    context.surface = mSurface.get();
    const auto coarse = _internal::CollisionField::neededFor(*mSurface, mSettings.radius)
        ? _internal::CollisionField::build(*mSurface, mSettings.radius) : nullptr;
    context.coarse = coarse.get();
    context.settings = &mSettings;
    context.angleOfRepose = angleOfRepose(mSettings.temperature);
    context.voxelSize = mSurface->voxelSize()[0];
    context.wind = mWind.get();
    context.domain.lo = Vec3d(-1e30, -1e30, activeWorldBox(*mSolid).min().z());
    context.domain.hi = Vec3d(1e30, 1e30, 0.0);
    Package p;
    p.position = start;
    p.volume = 4.0 / 3.0 * M_PI * radius * radius * radius;
    SurfaceProbe probe(*mSurface, context.coarse);
    Random random(mSettings.seed);
    Vec3d velocity = (mWind ? mWind->velocity(start) : Vec3d(0.0)) + Vec3d(0, 0, -mSettings.terminalSpeed);
    if (!fallUntilContact(p, velocity, context, probe, random)) {
        throw InvalidInput("a package dropped there never reaches a surface; drop it above the scene");
    }
    return p.position;
}

void Simulation::setNoStickMask(openvdb::BoolGrid::Ptr mask)
{
    if (mask && mask->transform() != mSolid->transform()) {
        throw InvalidInput("the no-stick mask's voxels are not the solid's (another voxel size?); build it "
                           "from the same meshes at the solid's voxel size");
    }
    mNoStick = std::move(mask);
}

openvdb::GridPtrVec Simulation::windState() const
{
    return mWind ? mWind->exportState() : openvdb::GridPtrVec();
}

void Simulation::checkGrids() const
{
    validateSettings(mSettings);
    for (const auto* g : {mSolid.get(), mSurface.get()}) {
        if (g->getGridClass() != openvdb::GRID_LEVEL_SET || !g->hasUniformVoxels()) {
            throw InvalidInput("grid '" + g->getName() + "' is not a level set with cubic voxels");
        }
    }
    if (mSolid->transform() != mSurface->transform()) {
        throw InvalidInput("solid and surface grids have different transforms");
    }
    // The tracer and the deposits map world to index as p / dx and back as ijk * dx: a grid from
    // another tool with a translated, rotated or non-linear transform would be snowed on in the wrong
    // place without a word.
    if (mSolid->transform().mapType() != openvdb::math::UniformScaleMap::mapType()) {
        throw InvalidInput("grid '" + mSolid->getName() + "' has a transform other than a plain voxel scale "
                           "(index (0, 0, 0) at the world origin, no rotation); resample it with "
                           "openvdb.tools or scan-convert the meshes with snowbuild.scan_convert");
    }
    if (mSolid->activeVoxelCount() == 0) throw InvalidInput("the solid level set is empty");
    const double dx = mSolid->voxelSize()[0];
    const double have = mSolid->background() / dx;
    const double need = requiredHalfWidth(mSettings.radius, dx);
    // The background is a float: r / dx + 2 voxels of it can read a few millionths of a voxel short.
    if (have + 1e-3 < need) {
        throw InvalidInput("the level set's narrow band is " + std::to_string(int(std::round(have))) +
            " voxels but packages of radius " + std::to_string(mSettings.radius) + " m need " +
            std::to_string(int(need)) + " for the collision test and the deposits; scan-convert with half_width=" +
            std::to_string(int(need)));
    }
    _internal::CollisionField::checkBudget(*mSurface, mSettings.radius, kCollisionBudgetBytes);
}

openvdb::FloatGrid::Ptr Simulation::surface() const
{
    const std::lock_guard<std::mutex> lock(*mSurfaceLock);
    if (mInPlace) {
        throw Busy("this Simulation's surface is being written by a frame running in another thread; read it "
                   "once runFrame() has returned");
    }
    return mSurface;
}

/// A frame runs on phi_D itself where nothing else holds it, keeping each leaf before its first write so
/// that a cancel or an error puts phi_D back (LeafBackup): a copy of the whole grid was the largest
/// allocation of a frame (a 512^3 frame's phi_D is 107 MB; it writes 59% of its leaves). Held elsewhere
/// (a bake writing the last frame's file while this one runs), phi_D stays as it is and the frame runs on
/// a copy.
FrameStats Simulation::runFrame(Interrupter* interrupter)
{
    const _internal::RunningCall running(*mRunning, "runFrame()");
    throwIfCanceled(interrupter, 0);
    struct InPlaceEnds  // on every way out, after a restore (made first: the backup's allocation can throw)
    {
        Simulation& sim;
        ~InPlaceEnds()
        {
            const std::lock_guard<std::mutex> lock(*sim.mSurfaceLock);
            sim.mInPlace = false;
        }
    } ends{*this};
    std::unique_ptr<LeafBackup> backup;
    {
        const std::lock_guard<std::mutex> lock(*mSurfaceLock);
        mInPlace = mSurface.use_count() == 1;
        if (mInPlace) backup = std::make_unique<LeafBackup>(mSurface->tree());
    }
    try {
        return runFrameOn(backup.get(), interrupter);
    } catch (...) {
        if (backup) backup->restore();
        throw;
    }
}

FrameStats Simulation::runFrameOn(LeafBackup* backup, Interrupter* interrupter)
{
    Stopwatch total, stage;
    openvdb::FloatGrid::Ptr work = backup ? mSurface : mSurface->deepCopy();  // a cancel leaves mSurface as it was

    const double dx = work->voxelSize()[0];
    FrameRun run{{*work, mSettings, {}, mSettings.minPackageVolume > 0 ? mSettings.minPackageVolume : kDefaultMinVoxels * dx * dx * dx},
                 {}, {}, backup};
    run.stats.frame = mFrame + 1;
    run.lastLayerShare = mLayerShare;
    run.context.surface = work.get();
    run.context.settings = &mSettings;
    run.context.angleOfRepose = angleOfRepose(mSettings.temperature);
    run.context.voxelSize = dx;

    // On a copy, so a cancel leaves the field of the last complete frame.
    std::shared_ptr<WindField> wind = updatedWind(*work, run.stats, interrupter);
    run.context.wind = wind.get();
    stage.lap();  // the solve is timed by itself (stats.wind.seconds), not as emission
    // A narrow phi_D answers the contact test's long reach from a coarse field, built at the start of the
    // frame and again, before the next batch is traced, once the re-initializations since the last
    // build have changed kCollisionRefreshShare of phi_D's voxels. Snow it has not seen yet is safe
    // (SurfaceProbe::maxStep): a package meets it at the fine band's edge instead of a radius away.
    // Rebuilt after every batch, the paper's rule (thousands of batches of small deposits a frame on a
    // slab with 10-voxel packages) spent three quarters of its time on it.
    std::shared_ptr<const _internal::CollisionField> coarse;
    std::int64_t unseen = 0;  // voxels re-initialized since the field was built
    auto refreshCoarse = [&] {
        if (!_internal::CollisionField::neededFor(*work, mSettings.radius)) return;
        coarse = _internal::CollisionField::build(*work, mSettings.radius, interrupter);
        run.context.coarse = coarse.get();
        unseen = 0;
        run.stats.timeCollision += stage.lap();
    };
    refreshCoarse();

    // The patch covers the footprint of the objects with their snow (phi_D < 0, so snow grown outward
    // still gets snowfall) and sits just above the current snow surface; in wind it is widened upwind
    // by the drift over the fall height (wind / v_t per metre of fall), so open ground downwind
    // receives the same snowfall as in still air.
    const openvdb::BBoxd surfaceBox = activeWorldBox(*work);
    const openvdb::BBoxd snowBox = insideWorldBox(*work);
    const double patchZ = surfaceBox.max().z() + dx;
    const Vec3d drift = wind ? wind->globalWind() * ((patchZ - snowBox.min().z()) / mSettings.terminalSpeed)
                             : Vec3d(0.0);
    Vec3d patchLo = snowBox.min(), patchHi = snowBox.max();
    for (int axis = 0; axis < 2; ++axis) {
        if (drift[axis] > 0.0) patchLo[axis] -= drift[axis];
        else patchHi[axis] -= drift[axis];
    }
    const double patchX = patchHi.x() - patchLo.x();
    const double patchY = patchHi.y() - patchLo.y();
    // A package is lost only once it has left everything it could still land on: the patch and phi_D's
    // narrow band (plus its own radius) sideways, the band's floor below.
    const double margin = mSettings.radius;
    for (int axis = 0; axis < 2; ++axis) {
        run.context.domain.lo[axis] = std::min(patchLo[axis], surfaceBox.min()[axis]) - margin;
        run.context.domain.hi[axis] = std::max(patchHi[axis], surfaceBox.max()[axis]) + margin;
    }
    run.context.domain.lo[2] = surfaceBox.min().z() - margin;
    run.context.solid = mSolid.get();
    run.context.noStick = mNoStick.get();

    const double vPackage = packageVolume(mSettings);
    const double wanted = mSettings.snowfall * patchX * patchY / vPackage + mCarry;
    if (!(wanted <= double(kMaxPackagesPerFrame))) {
        char patch[96];
        std::snprintf(patch, sizeof patch, "%.3g snow packages over a %.4g x %.4g m patch", wanted, patchX, patchY);
        throw ResourceLimit("this frame would emit " + std::string(patch) + ", more than the " + std::to_string(kMaxPackagesPerFrame) + " a frame may hold; use a larger "
            "package radius or less snowfall per frame, or keep the objects closer together");
    }
    const std::int64_t count = std::int64_t(std::floor(wanted));
    const double carry = wanted - double(count);
    Random random(mixSeed(mSettings.seed, std::uint64_t(mFrame + 1)));
    const std::vector<openvdb::Vec2d> starts = mSettings.depositDomain == DepositDomain::Hold
        ? jitteredPoints(count, patchLo.x(), patchLo.y(), patchX, patchY, random)
        : uniformPoints(count, patchLo.x(), patchLo.y(), patchX, patchY, random);
    for (std::int64_t i = 0; i < count; ++i) {
        Package p;
        p.position = Vec3d(starts[std::size_t(i)].x(), starts[std::size_t(i)].y(), patchZ);
        p.volume = vPackage;
        p.id = mixSeed(mixSeed(mSettings.seed, std::uint64_t(mFrame + 1)), std::uint64_t(i));
        run.queue.push_back(p);
    }
    run.stats.emitted = count;
    run.stats.volumeEmitted = double(count) * vPackage;
    run.stats.timeEmit = stage.lap();

    // The propagation buffer: deposits accumulate until bufferSize of them are pending (or the frame
    // runs out of packages), then one re-initialization covers everything they changed. Late in a frame
    // the trace batches are small (a few remainders each); re-initializing after each cost ~1 ms apiece.
    std::vector<Package> batch;
    std::int64_t pending = 0;
    ChangedVoxels changed(*work);
    MaskedReinitializer reinitialize(*work, kDepositReinit);
    MaskedReinitializer reinitializeLayers(*work, kLayerReinit);
    while (!run.queue.empty()) {
        const std::size_t n = std::min<std::size_t>(run.queue.size(), std::size_t(mSettings.bufferSize));
        batch.assign(run.queue.begin(), run.queue.begin() + std::ptrdiff_t(n));
        run.queue.erase(run.queue.begin(), run.queue.begin() + std::ptrdiff_t(n));
        const std::vector<TraceOutcome> outcomes = traceBatch(batch, run.context, interrupter);
        run.stats.timeTrace += stage.lap();

        const std::int64_t before = run.stats.deposits;
        applyBatch(run, batch, outcomes, changed);
        pending += run.stats.deposits - before;
        run.stats.timeDeposit += stage.lap();

        if (pending >= mSettings.bufferSize || run.queue.empty()) {
            const std::int64_t reinitialized =
                std::int64_t(reinitializeLayers(*work, changed.layers, interrupter, backup)) +
                std::int64_t(reinitialize(*work, changed.deposits, interrupter, backup));
            run.stats.reinitVoxels += reinitialized;
            unseen += reinitialized;
            changed.empty();
            pending = 0;
            ++run.stats.batches;
            run.stats.timeReinit += stage.lap();
            if (coarse && !run.queue.empty() &&
                double(unseen) >= kCollisionRefreshShare * double(work->activeVoxelCount())) {
                refreshCoarse();
            }
        }
        throwIfCanceled(interrupter);
    }
    // Past the last cancel. Only what this frame wrote can be newly pruned (frames end pruned), and the
    // backup would put such a leaf back whole (LeafBackup::restore makes its branch again).
    openvdb::tools::pruneLevelSet(work->tree());
    run.stats.timeReinit += stage.lap();

    // What phi_D grew by, by OpenVDB's own measure, so the statistics add up to V(phi_D) - V(phi_S)
    // exactly; the deposits' own measures (volumeDeposited) drive the remainders.
    const double volume = levelSetVolume(*work);
    run.stats.volumeAdded = volume - mSurfaceVolume;
    mSurfaceVolume = volume;
    // A frame on phi_D itself leaves its new leaves wherever the allocator had room, and the next
    // frame's reads of them are slower: Figure 10's deposits took 1.04-1.06 times as long as on a copy
    // (10 frames, 3 pairs). A copy made now lays the tree out afresh; it costs phi_D's size again, but
    // at the end of the frame, not beside its layers. Not for a large phi_D, where the memory matters
    // and the copy raised the 512^3 bunny's peak by 35-50 MB. (Should it fail, phi_D is still restored.)
    if (backup && work->memUsage() <= kCompactedSurfaceBytes) work = work->deepCopy();
    {
        const std::lock_guard<std::mutex> lock(*mSurfaceLock);
        mSurface = work;
    }
    mWind = wind;
    mFrame += 1;
    mCarry = carry;
    mLayerShare = run.stats.deposits > 0 ? double(run.layers) / double(run.stats.deposits) : 0.0;
    run.stats.timeTotal = total.lap();
    return run.stats;
}

void setThreadCount(int threads)
{
    static std::mutex mutex;
    static std::unique_ptr<tbb::global_control> control;
    std::lock_guard<std::mutex> lock(mutex);
    control.reset();
    if (threads < 0) throw InvalidInput("thread count must be >= 0 (0 = all cores)");
    if (threads > 0) {
        control = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                        std::size_t(threads));
    }
}

} // namespace snow
