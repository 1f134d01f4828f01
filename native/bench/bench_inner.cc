// Micro-benchmarks of the engine's inner operations (Google Benchmark), at the sizes a real run uses:
// dx = 2 cm, packages of r = 5 cm, the half width Simulation::requiredHalfWidth() asks for.
//
//   BM_ApplyDeposit        one stable deposit on level ground (applyDeposit)
//   BM_ReinitializeChanged the masked re-initialization after a full buffer of 128 deposits
//   BM_DrapedLayer         one draped layer (DrapedLayer: built, a height fit's measures, its plan)
//   BM_DrapedLayerFine     one draped layer 21 voxels a radius, its march scratch by lines or blocks
//   BM_DrapedLayerFig10    one draped layer at Figure 10's scale (r = 10.7 voxels) on a ball's flank
//   BM_ClosestPoint        a closest-point projection from near a sphere's surface
//   BM_CollisionFieldBuild the coarse collision field of a 10-voxel band for packages 15 voxels wide
//   BM_ProbePastTheBand    phi read 10 to 15 voxels off a sphere: by the field, or by a band that wide
//   BM_FallUntilContact    a wind package's fall, per step
//   BM_TracePackage        whole traces of packages dropped on level ground, per step
//   BM_FindDepositSite     the section 4.4 site test at a stable flat site
//
// All use real (wall) time, so rate counters agree with the time column and the re-initialization's TBB
// workers count; on a busy machine that includes preemption, so compare medians of repetitions.
// Timings live here (and in bench/microbench.py), never in pass/fail tests: ctest only checks that the
// benchmarks run and pass their own untimed sanity checks (micro_benchmarks_run).

#include "CollisionField.h"
#include "Deposit.h"
#include "Package.h"
#include "PackageTracer.h"
#include "SurfaceProbe.h"
#include "TestMeshes.h"  // native/tests: the same procedural meshes as the unit tests

#include "snow/AngleOfRepose.h"
#include "snow/Buildup.h"
#include "snow/Mesh.h"
#include "snow/ScanConvert.h"
#include "snow/ShapeFunction.h"
#include "snow/VdbFile.h"

#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdint>
#include <optional>
#include <vector>

namespace {

using namespace snow;
using namespace snow::_internal;
using openvdb::Vec3d;
using openvdb::Vec3s;

constexpr double kVoxel = 0.02;        // m
constexpr double kRadius = 0.05;       // package radius r (m), BuildupSettings' default
constexpr double kGroundHalf = 1.25;   // a level 2.5 m x 2.5 m field ...
constexpr double kGroundDepth = 0.2;   // ... 20 cm thick, its top at z = 0
constexpr double kSiteHalf = 1.0;      // sites stay this far from the centre: off the field's edges
constexpr double kSphereRadius = 0.5;  // m, centred on the origin

ScanOptions scanOptions()
{
    ScanOptions o;
    o.voxelSize = kVoxel;
    o.halfWidthVoxels = Simulation::requiredHalfWidth(kRadius, kVoxel);
    return o;
}

/// phi_S = phi_D of a level field without snow, with the trace context runFrame() would build for it.
/// Built once (scan conversion takes a while) and shared, read-only, by every benchmark.
struct Ground
{
    BuildupSettings settings;  // defaults: -5 C, r = 5 cm, alpha 0.8, bufferSize 128
    openvdb::FloatGrid::Ptr grid;
    TraceContext context;
    double patchZ = 0.0;       // height of the emitter patch, as runFrame() places it

    Ground()
    {
        settings.radius = kRadius;
        grid = scanConvert({test::box(Vec3s(-kGroundHalf, -kGroundHalf, -kGroundDepth), Vec3s(kGroundHalf, kGroundHalf, 0))},
                           scanOptions());
        grid->setName("surface");
        const openvdb::CoordBBox active = grid->evalActiveVoxelBoundingBox();
        const Vec3d lo = grid->indexToWorld(active.min()), hi = grid->indexToWorld(active.max());
        const double margin = 2.0 * settings.radius;
        context.surface = grid.get();
        context.settings = &settings;
        context.angleOfRepose = angleOfRepose(settings.temperature);
        context.voxelSize = kVoxel;
        context.domain.lo = Vec3d(lo.x() - margin, lo.y() - margin, lo.z());
        context.domain.hi = Vec3d(hi.x() + margin, hi.y() + margin, 0.0);
        patchZ = hi.z() + kVoxel;
    }
    Ground(const Ground&) = delete;
    Ground& operator=(const Ground&) = delete;
};

const Ground& ground()
{
    static const Ground g;
    return g;
}

const openvdb::FloatGrid& sphereGrid()
{
    static const openvdb::FloatGrid::Ptr g = scanConvert({test::sphere(kSphereRadius, Vec3d(0.0))}, scanOptions());
    return *g;
}

double packageVolume() { return 4.0 / 3.0 * M_PI * kRadius * kRadius * kRadius; }

/// A uniformly random point of the site area on the ground's top, at z = 0.
Vec3d randomGroundPoint(Random& random)
{
    return Vec3d((2.0 * random.uniform() - 1.0) * kSiteHalf, (2.0 * random.uniform() - 1.0) * kSiteHalf, 0.0);
}

/// The deposit site a trace finds at @a p on the ground: the closest point on phi_D, then section 4.4's
/// test with the package sphere (DepositDomain::PackageSphere). Empty when there is none.
std::optional<DepositSite> groundSite(const Ground& g, SurfaceProbe& probe, Vec3d p, std::uint64_t seed)
{
    Vec3d n;
    if (!probe.closestPoint(p, n)) return std::nullopt;
    Random random(seed);
    DepositSite site;
    if (!findDepositSite(p, n, kRadius, g.context.voxelSize, probe, random, site)) return std::nullopt;
    site.angle = surfaceAngle(n.z());
    site.radius = kRadius;
    return site;
}

/// The stable shape at @a site, built as DepositRule.cc's shapeAt() builds it.
DepositShape shapeAt(const Ground& g, const DepositSite& site)
{
    DepositShape shape;
    shape.centre = site.centre;
    shape.normal = site.normal;
    shape.profile.r = site.radius;
    shape.profile.alpha = g.settings.alpha;
    shape.profile.h = ShapeFunction::stableHeight(site.radius, site.angle, g.context.angleOfRepose);
    shape.floor = (site.surfacePoint - site.centre).length() + g.context.voxelSize;
    return shape;
}

/// @a count stable shapes at seeded random sites on the ground; empty when a site test failed.
std::vector<DepositShape> groundShapes(const Ground& g, int count, std::uint64_t seed)
{
    SurfaceProbe probe(*g.grid);
    Random random(seed);
    std::vector<DepositShape> shapes;
    for (int i = 0; i < count; ++i) {
        const auto site = groundSite(g, probe, randomGroundPoint(random), mixSeed(seed, std::uint64_t(i)));
        if (!site) return {};
        shapes.push_back(shapeAt(g, *site));
    }
    return shapes;
}

/// Put back, leaf by leaf, what deposits (and a re-initialization) changed in @a work: every leaf the
/// mask touches becomes the pristine leaf again, or the pristine tile where there was none, so the next
/// deposit meets the original topology (it must allocate the leaves above the band again).
void restore(openvdb::FloatGrid& work, const openvdb::FloatGrid& pristine, openvdb::MaskGrid& changed)
{
    using LeafT = openvdb::FloatTree::LeafNodeType;
    const auto acc = pristine.getConstAccessor();
    for (auto leaf = changed.tree().cbeginLeaf(); leaf; ++leaf) {
        const openvdb::Coord origin = leaf->origin();
        if (const LeafT* source = acc.probeConstLeaf(origin)) {
            work.tree().addLeaf(new LeafT(*source));  // replaces the changed leaf
        } else {
            work.tree().addTile(1, origin, acc.getValue(origin), acc.isValueOn(origin));
        }
    }
    changed.clear();
}

/// After the loop: the restores must have left @a work exactly as @a pristine, or the timings measured
/// deposits on snow instead of on bare ground.
bool sameAsPristine(const openvdb::FloatGrid& work, const openvdb::FloatGrid& pristine)
{
    return work.tree().leafCount() == pristine.tree().leafCount() &&
           work.tree().activeVoxelCount() == pristine.tree().activeVoxelCount();
}

openvdb::MaskGrid::Ptr emptyMask(const openvdb::FloatGrid& like)
{
    auto mask = openvdb::MaskGrid::create(false);
    mask->setTransform(like.transform().copy());
    return mask;
}

// ---- 1. one deposit ------------------------------------------------------------------------------------

/// One stable deposit on bare level ground per iteration. The sites lie on a 0.4 m lattice, farther
/// apart than a deposit reaches (r + band = 15 cm), and are visited in turn; after each deposit the
/// touched leaves are restored (untimed), so every deposit does the full work of a first one.
void BM_ApplyDeposit(benchmark::State& state)
{
    const Ground& g = ground();
    SurfaceProbe probe(*g.grid);
    std::vector<DepositShape> shapes;
    for (double x = -kSiteHalf; x <= kSiteHalf + 1e-9; x += 0.4) {
        for (double y = -kSiteHalf; y <= kSiteHalf + 1e-9; y += 0.4) {
            const auto site = groundSite(g, probe, Vec3d(x, y, 0.0), shapes.size());
            if (!site) {
                state.SkipWithError("no deposit site on the level ground");
                return;
            }
            shapes.push_back(shapeAt(g, *site));
        }
    }
    const openvdb::FloatGrid::Ptr work = g.grid->deepCopy();
    const openvdb::MaskGrid::Ptr changed = emptyMask(*work);
    std::size_t next = 0;
    double added = 0.0, voxels = 0.0;
    for (auto _ : state) {
        added += applyDeposit(*work, *changed, shapes[next]);
        state.PauseTiming();
        voxels += double(changed->activeVoxelCount());
        restore(*work, *g.grid, *changed);
        next = (next + 1) % shapes.size();
        state.ResumeTiming();
    }
    if (!sameAsPristine(*work, *g.grid)) state.SkipWithError("restoring the ground between deposits failed");
    const double n = double(state.iterations());
    state.counters["deposits/s"] = benchmark::Counter(n, benchmark::Counter::kIsRate);
    state.counters["voxels"] = benchmark::Counter(voxels, benchmark::Counter::kAvgIterations);
    state.counters["added_cm3"] = benchmark::Counter(added * 1e6, benchmark::Counter::kAvgIterations);
    state.counters["shape_cm3"] = shapes[0].profile.volume() * 1e6;
}
BENCHMARK(BM_ApplyDeposit)->Unit(benchmark::kMicrosecond)->UseRealTime();

// ---- 2. the masked re-initialization after a full buffer ----------------------------------------------

/// reinitializeChanged() after a full propagation buffer (BuildupSettings::bufferSize = 128 deposits)
/// scattered over the ground, as runFrame() calls it. Applying the deposits and restoring the ground
/// afterwards are untimed.
void BM_ReinitializeChanged(benchmark::State& state)
{
    const Ground& g = ground();
    const std::vector<DepositShape> shapes = groundShapes(g, g.settings.bufferSize, 7);
    if (shapes.empty()) {
        state.SkipWithError("no deposit site on the level ground");
        return;
    }
    const openvdb::FloatGrid::Ptr work = g.grid->deepCopy();
    const openvdb::MaskGrid::Ptr changed = emptyMask(*work);
    double voxels = 0.0;
    for (auto _ : state) {
        state.PauseTiming();
        for (const DepositShape& shape : shapes) applyDeposit(*work, *changed, shape);
        const openvdb::MaskGrid::Ptr written = changed->deepCopy();
        state.ResumeTiming();
        voxels += double(reinitializeChanged(*work, *changed));
        state.PauseTiming();
        // What the deposits wrote and what was re-initialized: the mask is clipped to the voxels near
        // the surface, the deposits wrote the band's whole thickness.
        written->tree().topologyUnion(changed->tree());
        changed->clear();
        restore(*work, *g.grid, *written);
        state.ResumeTiming();
    }
    if (!sameAsPristine(*work, *g.grid)) state.SkipWithError("restoring the ground between buffers failed");
    state.counters["deposits"] = double(shapes.size());
    state.counters["voxels"] = benchmark::Counter(voxels, benchmark::Counter::kAvgIterations);
    state.counters["voxels/s"] = benchmark::Counter(voxels, benchmark::Counter::kIsRate);
    state.counters["deposits/s"] = benchmark::Counter(double(shapes.size()) * double(state.iterations()),
                                                      benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ReinitializeChanged)->Unit(benchmark::kMillisecond)->UseRealTime();

/// One draped layer as drapeLayer() pays for it: the layer itself (the flood over the voxels near the
/// surface, their feet, the objects' voxels under it, the rim taper), a dozen measures (a height fit)
/// and the plan with its air march, kHoldMaxDomain package radii wide, on the ball at @a polar degrees
/// from its top: level there, curved and near the limit's rim further down.
void BM_DrapedLayer(benchmark::State& state, double polar)
{
    const openvdb::FloatGrid& ball = sphereGrid();
    const double a = polar * M_PI / 180.0;
    const Vec3d site(kSphereRadius * std::sin(a), 0.0, kSphereRadius * std::cos(a));
    const double widest = kHoldMaxDomain * kRadius, aor = angleOfRepose(BuildupSettings().temperature);
    double writes = 0.0;
    for (auto _ : state) {
        const DrapedLayer layer(ball, ball, site, widest, aor, kHoldDrapeVoxels * kVoxel);
        double measured = 0.0;
        for (int i = 1; i <= 12; ++i) measured += layer.measure(widest, 0.8, layer.maxHeight() * i / 12.0);
        const DepositPlan plan = layer.plan(widest, 0.8, 0.5 * layer.maxHeight());
        benchmark::DoNotOptimize(measured);
        if (!(plan.added > 0.0)) state.SkipWithError("the layer added nothing");
        writes += double(plan.writes.size());
    }
    state.counters["writes"] = benchmark::Counter(writes, benchmark::Counter::kAvgIterations);
    state.counters["layers/s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK_CAPTURE(BM_DrapedLayer, ball_top, 0.0)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_DrapedLayer, ball_side_50deg, 50.0)->Unit(benchmark::kMillisecond)->UseRealTime();

/// A level field at 21 voxels a package radius (the 256^3 bunny's; the field's 2 cm voxels give 2.5),
/// built once: a draped layer's box there is 5.4 million voxels, past kBlockedScratchVoxels.
const openvdb::FloatGrid& fineField()
{
    static const openvdb::FloatGrid::Ptr g = [] {
        ScanOptions o;
        o.voxelSize = kRadius / 21.0;
        o.halfWidthVoxels = Simulation::requiredHalfWidth(kRadius, o.voxelSize);
        const float half = float(kHoldMaxDomain * kRadius + 0.05);
        return scanConvert({test::box(Vec3s(-half, -half, -0.1f), Vec3s(half, half, 0.0f))}, o);
    }();
    return *g;
}

/// One draped layer as BM_DrapedLayer, kHoldMaxDomain package radii wide on fineField(), its plan's
/// march scratch by z-lines (state.range(0) == 0) or by blocks (1), side by side: per write, the
/// layer's cost should follow what it writes, not its box.
void BM_DrapedLayerFine(benchmark::State& state)
{
    const openvdb::FloatGrid& field = fineField();
    const double widest = kHoldMaxDomain * kRadius, aor = angleOfRepose(BuildupSettings().temperature);
    const auto layout = state.range(0) ? DrapedLayer::ScratchLayout::ByBlocks : DrapedLayer::ScratchLayout::ByLines;
    const double dx = field.voxelSize()[0];
    double writes = 0.0;
    for (auto _ : state) {
        const DrapedLayer layer(field, field, Vec3d(0.0), widest, aor, kHoldDrapeVoxels * dx);
        const DepositPlan plan = layer.plan(widest, 0.8, 0.5 * layer.maxHeight(), layout);
        if (!(plan.added > 0.0)) state.SkipWithError("the layer added nothing");
        writes += double(plan.writes.size());
    }
    state.counters["writes"] = benchmark::Counter(writes, benchmark::Counter::kAvgIterations);
    state.counters["ns/write"] = benchmark::Counter(writes, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_DrapedLayerFine)->ArgName("blocks")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

/// One draped layer at the Figure 10 bunny's scale, where its deposits spend their time: r = 0.1 m at
/// dx = 1.2/128 m (10.7 voxels), kHoldMaxDomain package radii wide, on a 0.3 m ball 40 degrees from its
/// top, built, measured at five radii and eight heights (the search drapeLayer() made before it took
/// the widest first; kept so runs compare across builds) and planned at full height. Every layer of a
/// 12-frame run there ended at the widest radius, 94% of them at full height.
void BM_DrapedLayerFig10(benchmark::State& state)
{
    constexpr double r = 0.1, ball = 0.3;
    static const openvdb::FloatGrid::Ptr field = [] {
        ScanOptions o;
        o.voxelSize = 1.2 / 128.0;
        o.halfWidthVoxels = Simulation::requiredHalfWidth(r, o.voxelSize);
        return scanConvert({test::sphere(ball, Vec3d(0.0))}, o);
    }();
    const double a = 40.0 * M_PI / 180.0, dx = field->voxelSize()[0];
    const Vec3d site(ball * std::sin(a), 0.0, ball * std::cos(a));
    const double widest = kHoldMaxDomain * r, aor = angleOfRepose(BuildupSettings().temperature);
    double writes = 0.0;
    for (auto _ : state) {
        const DrapedLayer layer(*field, *field, site, widest, aor, kHoldDrapeVoxels * dx);
        double measured = 0.0;
        for (double radius = kHoldDomain * r; radius < widest; radius = std::min(radius * 1.25, widest)) {
            measured += layer.measure(radius, 0.8, layer.maxHeight());
        }
        for (int i = 1; i <= 8; ++i) measured += layer.measure(widest, 0.8, layer.maxHeight() * i / 8.0);
        const DepositPlan plan = layer.plan(widest, 0.8, layer.maxHeight());
        benchmark::DoNotOptimize(measured);
        if (!(plan.added > 0.0)) state.SkipWithError("the layer added nothing");
        writes += double(plan.writes.size());
    }
    state.counters["writes"] = benchmark::Counter(writes, benchmark::Counter::kAvgIterations);
    state.counters["ns/write"] = benchmark::Counter(writes, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_DrapedLayerFig10)->Unit(benchmark::kMillisecond)->UseRealTime();

// ---- 3. a closest-point projection -----------------------------------------------------------------------

/// SurfaceProbe::closestPoint() from seeded random points within r of a sphere's surface (where a
/// package in contact, |phi| <= r, projects itself), visited in turn.
void BM_ClosestPoint(benchmark::State& state)
{
    const openvdb::FloatGrid& grid = sphereGrid();
    std::vector<Vec3d> points(4096);
    Random random(11);
    for (Vec3d& p : points) {
        const double z = 2.0 * random.uniform() - 1.0, a = 2.0 * M_PI * random.uniform();
        const double s = std::sqrt(1.0 - z * z);
        p = Vec3d(s * std::cos(a), s * std::sin(a), z) * (kSphereRadius + (2.0 * random.uniform() - 1.0) * kRadius);
    }
    SurfaceProbe probe(grid);
    std::size_t next = 0;
    std::int64_t failed = 0;
    for (auto _ : state) {
        Vec3d x = points[next], n;
        failed += !probe.closestPoint(x, n);
        benchmark::DoNotOptimize(x);
        benchmark::DoNotOptimize(n);
        next = (next + 1) % points.size();
    }
    // Untimed check that the projections land on the surface.
    double worst = 0.0;
    for (Vec3d x : points) {
        Vec3d n;
        probe.closestPoint(x, n);
        worst = std::max(worst, std::abs(x.length() - kSphereRadius));
    }
    if (failed > 0 || worst > 0.25 * kVoxel) state.SkipWithError("closest points missed the sphere");
    state.counters["projections/s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
    state.counters["max_error_mm"] = worst * 1e3;
}
BENCHMARK(BM_ClosestPoint)->Unit(benchmark::kNanosecond)->UseRealTime();

// ---- 3b. the coarse collision field -------------------------------------------------------------------------

constexpr double kWideRadius = 0.3;  // packages 15 voxels wide: past the 10-voxel fine band

/// The sphere's level set with the fine band (10 voxels) or the band of r / dx + 2 (17) for kWideRadius.
const openvdb::FloatGrid& sphereWithBand(bool wide)
{
    auto scan = [](double halfWidth) {
        ScanOptions o = scanOptions();
        o.halfWidthVoxels = halfWidth;
        return scanConvert({test::sphere(kSphereRadius, Vec3d(0.0))}, o);
    };
    static const openvdb::FloatGrid::Ptr fine = scan(Simulation::requiredHalfWidth(kWideRadius, kVoxel));
    static const openvdb::FloatGrid::Ptr wideBand = scan(std::ceil(kWideRadius / kVoxel) + 2.0);
    return wide ? *wideBand : *fine;
}

/// CollisionField::build() on the sphere's 10-voxel band: what a frame pays after each re-initialization.
void BM_CollisionFieldBuild(benchmark::State& state)
{
    const openvdb::FloatGrid& fine = sphereWithBand(false);
    std::shared_ptr<const CollisionField> field;
    for (auto _ : state) {
        field = CollisionField::build(fine, kWideRadius);
        benchmark::DoNotOptimize(field.get());
    }
    state.counters["coarse_voxels"] = double(field->grid().activeVoxelCount());
    state.counters["fine_voxels"] = double(fine.activeVoxelCount());
}
BENCHMARK(BM_CollisionFieldBuild)->Unit(benchmark::kMillisecond)->UseRealTime();

/// SurfaceProbe::value() at seeded random points 10 to 15 voxels off the sphere, where the contact
/// test reads: arg 1 on the 10-voxel band with the collision field (past the trusted width, two
/// stencils), arg 0 on a band of r / dx + 2 voxels (one). Untimed check: the value is the distance.
void BM_ProbePastTheBand(benchmark::State& state)
{
    const bool field = state.range(0) != 0;
    const openvdb::FloatGrid& grid = sphereWithBand(!field);
    const auto coarse = field ? CollisionField::build(grid, kWideRadius) : nullptr;
    std::vector<Vec3d> points(4096);
    Random random(5);
    for (Vec3d& p : points) {
        const double z = 2.0 * random.uniform() - 1.0, a = 2.0 * M_PI * random.uniform();
        const double s = std::sqrt(1.0 - z * z);
        p = Vec3d(s * std::cos(a), s * std::sin(a), z) * (kSphereRadius + (10.0 + 5.0 * random.uniform()) * kVoxel);
    }
    SurfaceProbe probe(grid, coarse.get());
    std::size_t next = 0;
    for (auto _ : state) {
        benchmark::DoNotOptimize(probe.value(points[next]));
        next = (next + 1) % points.size();
    }
    double worst = 0.0;
    for (const Vec3d& p : points) worst = std::max(worst, std::abs(probe.value(p) - (p.length() - kSphereRadius)));
    // Fast sweeping is first order: 0.6 voxels off at worst on this 0.5 m sphere (0.15 coarse voxels).
    if (worst > kVoxel) state.SkipWithError("the probe's distances past the band are off by more than a voxel");
    state.counters["reads/s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
    state.counters["max_error_mm"] = worst * 1e3;
}
BENCHMARK(BM_ProbePastTheBand)->ArgName("field")->Arg(0)->Arg(1)->Unit(benchmark::kNanosecond)->UseRealTime();

// ---- 4. package steps ---------------------------------------------------------------------------------------

/// Per-step counters for a loop that took @a steps steps in all.
void stepCounters(benchmark::State& state, double steps)
{
    state.counters["steps"] = benchmark::Counter(steps, benchmark::Counter::kAvgIterations);
    state.counters["steps/s"] = benchmark::Counter(steps, benchmark::Counter::kIsRate);
    state.counters["s/step"] = benchmark::Counter(steps, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

/// A wind package at a seeded random point of the site area, @a height above the emitter patch.
Package dropped(const Ground& g, Random& random, double height, std::uint64_t id)
{
    Package p;
    p.position = randomGroundPoint(random) + Vec3d(0.0, 0.0, g.patchZ + height);
    p.volume = packageVolume();
    p.kind = PackageKind::Wind;
    p.id = id;
    return p;
}

/// fallUntilContact() of packages dropped 1 m above the patch in still air: the fall alone, per step.
void BM_FallUntilContact(benchmark::State& state)
{
    const Ground& g = ground();
    SurfaceProbe probe(*g.grid);
    Random positions(3);
    double steps = 0.0;
    std::int64_t missed = 0;
    for (auto _ : state) {
        Package p = dropped(g, positions, 1.0, 0);
        Vec3d velocity(0.0, 0.0, -g.settings.terminalSpeed);
        Random random(p.id);
        missed += !fallUntilContact(p, velocity, g.context, probe, random);
        benchmark::DoNotOptimize(p.position);
        steps += p.steps;
    }
    if (missed > 0) state.SkipWithError("a dropped package never reached the ground");
    stepCounters(state, steps);
}
BENCHMARK(BM_FallUntilContact)->Unit(benchmark::kMicrosecond)->UseRealTime();

/// Whole tracePackage() calls of packages dropped @a height above the emitter patch on the level ground:
/// the fall, the closest-point projection, the stability test and the deposit-site test, per step.
/// From the patch itself (height 0, where runFrame() emits) a trace takes only a few steps.
void BM_TracePackage(benchmark::State& state, double height)
{
    const Ground& g = ground();
    SurfaceProbe probe(*g.grid);
    Random positions(5);
    double steps = 0.0;
    std::int64_t notDeposited = 0;
    std::uint64_t id = 0;
    for (auto _ : state) {
        Package p = dropped(g, positions, height, mixSeed(5, id++));
        const TraceOutcome outcome = tracePackage(p, g.context, probe);
        notDeposited += outcome.end != TraceOutcome::End::Deposit;
        benchmark::DoNotOptimize(outcome.site.centre);
        steps += p.steps;
    }
    if (notDeposited > 0) state.SkipWithError("a package dropped on level ground did not deposit");
    state.counters["packages/s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
    stepCounters(state, steps);
}
BENCHMARK_CAPTURE(BM_TracePackage, from_patch, 0.0)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_TracePackage, from_1m_above, 1.0)->Unit(benchmark::kMicrosecond)->UseRealTime();

/// findDepositSite() with the package sphere at stable flat sites (already on the surface, normal +Z).
void BM_FindDepositSite(benchmark::State& state)
{
    const Ground& g = ground();
    SurfaceProbe probe(*g.grid);
    std::vector<Vec3d> points(1024), normals(points.size());
    Random positions(9);
    for (std::size_t i = 0; i < points.size(); ++i) {
        points[i] = randomGroundPoint(positions);
        if (!probe.closestPoint(points[i], normals[i])) {
            state.SkipWithError("no closest point on the level ground");
            return;
        }
    }
    std::size_t next = 0;
    std::int64_t failed = 0;
    Random random(13);
    for (auto _ : state) {
        DepositSite site;
        failed += !findDepositSite(points[next], normals[next], kRadius, g.context.voxelSize, probe, random, site);
        benchmark::DoNotOptimize(site.centre);
        next = (next + 1) % points.size();
    }
    if (failed > 0) state.SkipWithError("the site test failed on level ground");
    state.counters["sites/s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_FindDepositSite)->Unit(benchmark::kMicrosecond)->UseRealTime();

} // namespace

int main(int argc, char** argv)
{
    snow::initializeOpenVdb();
    benchmark::Initialize(&argc, argv);
    if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    return 0;
}
