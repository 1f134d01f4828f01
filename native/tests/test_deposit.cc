// One deposit's raise of phi_D and the masked re-initialization of what deposits changed (Deposit.h).
#include "TestMeshes.h"

#include "BoxBits.h"
#include "Deposit.h"
#include "FaceDilation.h"
#include "FootLimits.h"
#include "TaperRounds.h"
#include "TreeOrder.h"

#include "snow/Error.h"
#include "snow/Measure.h"
#include "snow/ScanConvert.h"
#include "snow/VdbFile.h"

#include <openvdb/math/Stencils.h>
#include <openvdb/tools/Morphology.h>

#include <tbb/task_arena.h>

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdint>
#include <vector>

using namespace snow;
using namespace snow::_internal;

namespace {

constexpr double kVoxel = 0.02;

// A level top at z = 0 in a band wide enough for a package of 0.1 m, as the Simulation keeps it.
openvdb::FloatGrid::Ptr ground()
{
    initializeOpenVdb();
    ScanOptions o;
    o.voxelSize = kVoxel;
    o.halfWidthVoxels = 7.0;
    return scanConvert({test::box({-1.0f, -1.0f, -0.3f}, {1.0f, 1.0f, 0.0f})}, o);
}

float at(const openvdb::FloatGrid& g, const openvdb::Vec3d& p)
{
    float v;
    sampleWorld(g, &p, 1, &v);
    return v;
}

DepositShape mound(double r, double h)
{
    DepositShape shape;
    shape.centre = openvdb::Vec3d(0.0);
    shape.normal = openvdb::Vec3d(0.0, 0.0, 1.0);
    shape.profile = ShapeFunction{r, h, 0.8};
    shape.floor = r;
    return shape;
}

} // namespace

TEST(Deposit, RaisesTheShapeAndAddsItsVolume)
{
    auto surface = ground();
    const DepositShape shape = mound(0.1, 0.05);
    const double measured = measureDeposit(*surface, shape);
    openvdb::MaskGrid changed(false);
    const double added = applyDeposit(*surface, changed, shape);
    // The smeared Heaviside sees the profile to within a few per cent at 5 voxels a radius.
    EXPECT_NEAR(measured, shape.profile.volume(), 0.05 * shape.profile.volume());
    EXPECT_DOUBLE_EQ(added, measured);
    const double top = shape.profile(0.0);  // the smoothing rounds the apex below h
    EXPECT_NEAR(at(*surface, {0.0, 0.0, top}), 0.0, 0.25 * kVoxel);
    EXPECT_NEAR(at(*surface, {0.3, 0.0, 0.05}), 0.05, 0.1 * kVoxel);       // untouched beyond r
    EXPECT_GT(changed.tree().activeVoxelCount(), 0u);
}

TEST(Deposit, ADryRunMeasuresWhatThePlanAddsToTheLastBits)
{
    // DepositDomain::Hold plans a stall's shape only when no draped layer replaces it, comparing the dry
    // run's volume instead: the same sum over the same voxels in the same order, scaled by dx^3 in
    // another order ((s dx) dx dx against s dx^3), so the two agree to a rounding.
    auto surface = ground();
    openvdb::MaskGrid changed(false);
    applyDeposit(*surface, changed, mound(0.12, 0.06));  // a bump, so shapes lie partly inside snow
    int compared = 0;
    for (int i = 0; i < 40; ++i) {
        DepositShape shape = mound(0.04 + 0.004 * i, 0.01 + 0.002 * (i % 7));
        shape.centre = openvdb::Vec3d(0.013 * (i % 9) - 0.05, 0.011 * (i % 5) - 0.02, 0.002 * (i % 11));
        shape.normal = openvdb::Vec3d(0.05 * (i % 3), -0.04 * (i % 4), 1.0).unit();
        shape.floor = kVoxel * (1 + i % 3);
        const double measured = measureDeposit(*surface, shape), planned = planDeposit(*surface, shape).added;
        EXPECT_LE(std::abs(measured - planned), 4e-16 * planned) << "shape " << i;
        compared += measured > 0.0;
    }
    EXPECT_GT(compared, 30);
}

TEST(Deposit, MaskedReinitializationRestoresDistanceOnlyWhereChanged)
{
    auto surface = ground();
    openvdb::MaskGrid changed(false);
    applyDeposit(*surface, changed, mound(0.1, 0.05));
    const auto untouched = surface->deepCopy();
    MaskedReinitializer reinitialize(*surface);
    const std::size_t voxels = reinitialize(*surface, changed);
    EXPECT_GE(voxels, changed.tree().activeVoxelCount() / 2);

    // Inside the mask: a distance again (|grad phi| = 1 near the zero crossing). Outside: bit for bit.
    double worst = 0.0;
    std::size_t outsideChanged = 0, near = 0;
    openvdb::math::GradStencil<openvdb::FloatGrid> stencil(*surface);
    for (auto it = surface->tree().cbeginValueOn(); it; ++it) {
        const openvdb::Coord ijk = it.getCoord();
        if (changed.tree().isValueOn(ijk)) {
            if (std::abs(*it) < 1.5 * kVoxel) {
                stencil.moveTo(ijk);
                worst = std::max(worst, std::abs(stencil.gradient().length() - 1.0));
                ++near;
            }
        } else if (*it != untouched->tree().getValue(ijk)) {
            ++outsideChanged;
        }
    }
    EXPECT_GT(near, 50u);
    EXPECT_LT(worst, 0.25);
    EXPECT_EQ(outsideChanged, 0u);
}

TEST(Deposit, MaskedReinitializationReachesOnlyNearTheZeroCrossing)
{
    // The band is 7 voxels wide; a deposit rewrites all of it under the mound, but only the voxels
    // within kReinitReachVoxels of the new surface are re-initialized. The surface itself comes out as
    // with a re-initialization of the whole changed region.
    auto near = ground();
    openvdb::MaskGrid changed(false);
    applyDeposit(*near, changed, mound(0.1, 0.05));
    auto whole = near->deepCopy();
    openvdb::MaskGrid changedWhole(false);
    changedWhole.tree().topologyUnion(changed.tree());
    const std::size_t nearVoxels = MaskedReinitializer(*near)(*near, changed);
    ReinitOptions everywhere = kDepositReinit;
    everywhere.reachVoxels = 1e30;
    const std::size_t wholeVoxels = MaskedReinitializer(*whole, everywhere)(*whole, changedWhole);
    EXPECT_LT(nearVoxels, wholeVoxels * 3 / 4);
    const float reach = float(kReinitReachVoxels * kVoxel);
    double worst = 0.0;
    for (auto it = changed.tree().cbeginValueOn(); it; ++it) {
        const float value = near->tree().getValue(it.getCoord());
        EXPECT_LE(std::abs(value), reach + 0.5f * float(kVoxel));
        if (std::abs(value) < 1.5 * kVoxel) {
            worst = std::max(worst, double(std::abs(value - whole->tree().getValue(it.getCoord()))));
        }
    }
    EXPECT_LT(worst, 0.05 * kVoxel);
    EXPECT_NEAR(levelSetVolume(*near), levelSetVolume(*whole), 1e-3 * levelSetVolume(*whole));
}

TEST(Deposit, MaskedReinitializationCanBeCanceled)
{
    auto surface = ground();
    openvdb::MaskGrid changed(false);
    applyDeposit(*surface, changed, mound(0.1, 0.05));
    Interrupter interrupter;
    interrupter.cancel();
    MaskedReinitializer reinitialize(*surface);
    EXPECT_THROW(reinitialize(*surface, changed, &interrupter), Cancelled);
}

namespace {

constexpr double kLayerVoxel = 0.01;

openvdb::FloatGrid::Ptr scanned(const std::vector<Mesh>& meshes)
{
    initializeOpenVdb();
    ScanOptions o;
    o.voxelSize = kLayerVoxel;
    o.halfWidthVoxels = 10.0;
    return scanConvert(meshes, o);
}

} // namespace

TEST(Deposit, DrapedLayerFollowsACurvedSurfaceAndAddsWhatItMeasures)
{
    // A ball of 0.2 m and a layer 0.3 m wide on its top: no tangent plane's shape fits there.
    const auto solid = scanned({test::sphere(0.2, openvdb::Vec3d(0.0))});
    auto surface = solid->deepCopy();
    const double before = levelSetVolume(*surface), height = 3.0 * kLayerVoxel;
    const DrapedLayer layer(*surface, *solid, openvdb::Vec3d(0, 0, 0.2), 0.3, 15.0, 4.0 * kLayerVoxel);
    const double measured = layer.measure(0.3, 0.8, height);
    const DepositPlan plan = layer.plan(0.3, 0.8, height);
    EXPECT_NEAR(plan.added, measured, 1e-12);
    ASSERT_GT(measured, 1e-3);  // about 0.6 h over the cap's ~0.25 m^2
    const float under = at(*surface, openvdb::Vec3d(0, 0, -0.2));
    const float flank = at(*surface, openvdb::Vec3d(0.2, 0, 0));
    openvdb::MaskGrid changed(false);
    applyPlan(*surface, changed, plan);
    MaskedReinitializer(*surface, kLayerReinit)(*surface, changed);
    // The top rises by F(0) = (1 - alpha / 2) h; the volume OpenVDB measures is what the layer measured.
    EXPECT_NEAR(at(*surface, openvdb::Vec3d(0, 0, 0.2 + 0.6 * height)), 0.0, 0.5 * kLayerVoxel);
    EXPECT_NEAR(levelSetVolume(*surface) - before, measured, 0.03 * measured);
    // Nothing under the ball or on its vertical flank, past the limit.
    EXPECT_EQ(at(*surface, openvdb::Vec3d(0, 0, -0.2)), under);
    EXPECT_NEAR(at(*surface, openvdb::Vec3d(0.2, 0, 0)), flank, 0.1 * kLayerVoxel);
}

TEST(Deposit, DrapedLayerLowersOnlyTheNewSurfacesBand)
{
    // The ball's cap at the layer's full height: it lowers phi_D from the re-initialization's reach
    // under the old crossing to its height and that reach above it, and marches the air further out;
    // nothing deeper (lowering it would move no crossing), yet every voxel of that span under the cap.
    const auto solid = scanned({test::sphere(0.2, openvdb::Vec3d(0.0))});
    const auto surface = solid->deepCopy();
    const double height = 4.0 * kLayerVoxel, depth = kReinitReachVoxels * kLayerVoxel;
    const DrapedLayer layer(*surface, *solid, openvdb::Vec3d(0, 0, 0.2), 0.3, 15.0, height);
    const DepositPlan plan = layer.plan(0.3, 0.8, height);
    ASSERT_GT(plan.added, 1e-3);
    auto acc = surface->getConstAccessor();
    std::int64_t deeper = 0, span = 0;
    for (const auto& [ijk, value] : plan.writes) {
        const float old = acc.getValue(ijk);
        if (old < -depth - 1e-6) ++deeper;
        if (old >= -depth && old <= 0.0f) ++span;
    }
    EXPECT_EQ(deeper, 0);
    // The top's column: every voxel within the reach under the crossing is written (those half a voxel
    // off the reach's end left out: the scan's values there could fall either side of it).
    std::int64_t column = 0, written = 0;
    for (int k = -int(kReinitReachVoxels); k <= 0; ++k) {
        const openvdb::Coord ijk(0, 0, 20 + k);
        if (acc.getValue(ijk) < -depth + 0.5 * kLayerVoxel || acc.getValue(ijk) > 0.0f) continue;
        ++column;
        for (const auto& w : plan.writes) written += w.first == ijk;
    }
    EXPECT_GE(column, 2);
    EXPECT_EQ(written, column);
    EXPECT_GT(span, 0);
}

TEST(Deposit, DrapedLayerNeverComesOutOnAWallsOtherFace)
{
    // A ground with a wall two voxels thick standing on it; the layer's site right at the wall's foot.
    const auto solid = scanned({test::box({-0.5f, -0.5f, -0.2f}, {0.5f, 0.5f, 0.0f}),
                                test::box({0.0f, -0.5f, 0.0f}, {0.02f, 0.5f, 0.3f})});
    auto surface = solid->deepCopy();
    const DrapedLayer layer(*surface, *solid, openvdb::Vec3d(-0.015, 0, 0), 0.3, 15.0, 4.0 * kLayerVoxel);
    const DepositPlan plan = layer.plan(0.3, 0.8, 3.0 * kLayerVoxel);
    ASSERT_GT(plan.added, 1e-3);
    std::int64_t farSide = 0, wallFace = 0;
    for (const auto& [ijk, value] : plan.writes) {
        const openvdb::Vec3d x = ijk.asVec3d() * kLayerVoxel;
        if (x.x() > 0.02 + 0.5 * kLayerVoxel) ++farSide;
        // The wall's near face (vertical) within the air well above the layer holds no snow.
        if (x.z() > 0.1 && value <= 0.0f && surface->tree().getValue(ijk) > 0.0f) ++wallFace;
    }
    EXPECT_EQ(farSide, 0);
    EXPECT_EQ(wallFace, 0);
}

// The layer's candidates (BoxBits.h): the bit dilation must set exactly the voxels within the reach
// (Chebyshev) of a set one, clipped to the box, also across words (a z-line of 150 voxels) and for a
// reach past a word's 63.
TEST(Deposit, BoxBitsDilationMatchesTheBruteForceBox)
{
    const int nx = 9, ny = 7, nz = 150;
    std::vector<openvdb::Coord> seeds{{0, 0, 0}, {4, 3, 63}, {8, 6, 64}, {2, 5, 149}, {6, 1, 100}};
    for (int reach : {0, 1, 3, 7, 70}) {
        BoxBits bits(nx, ny, nz);
        for (const auto& s : seeds) bits.set(s[0], s[1], s[2]);
        std::vector<std::uint8_t> got(std::size_t(nx) * ny * nz, 0);
        std::atomic<int> count{0};
        bits.dilated(reach).forEachSet([] { return 0; }, [&](int&, int x, int y, int z) {
            ASSERT_TRUE(x >= 0 && x < nx && y >= 0 && y < ny && z >= 0 && z < nz);
            got[(std::size_t(x) * ny + y) * nz + z] = 1;
            ++count;
        });
        int expected = 0;
        for (int x = 0; x < nx; ++x)
            for (int y = 0; y < ny; ++y)
                for (int z = 0; z < nz; ++z) {
                    bool in = false;
                    for (const auto& s : seeds)
                        in = in || (std::abs(x - s[0]) <= reach && std::abs(y - s[1]) <= reach && std::abs(z - s[2]) <= reach);
                    expected += in;
                    EXPECT_EQ(got[(std::size_t(x) * ny + y) * nz + z], in ? 1 : 0) << x << " " << y << " " << z << " reach " << reach;
                }
        EXPECT_EQ(count.load(), expected) << "reach " << reach;
    }
}

// The rim taper runs in parallel rounds on 2 threads or more and as a Dijkstra search on one: the same
// least values either way, so the layer's writes must be the same bit for bit. The layer on the ball's
// top reaches past the limit on its flanks: 1,150 rims start the search, past kParallelTaperSeeds.
TEST(Deposit, DrapedLayerIsTheSameOnOneThreadAndTwo)
{
    const auto solid = scanned({test::sphere(0.2, openvdb::Vec3d(0.0))});
    auto planOn = [&](int threads) {
        tbb::task_arena arena(threads);
        DepositPlan plan;
        arena.execute([&] {
            const DrapedLayer layer(*solid, *solid, openvdb::Vec3d(0.02, 0, 0.199), 0.3, 15.0, 4.0 * kLayerVoxel);
            plan = layer.plan(0.3, 0.8, 3.0 * kLayerVoxel);
        });
        return plan;
    };
    const DepositPlan one = planOn(1), two = planOn(2);
    ASSERT_GT(one.added, 1e-3);
    EXPECT_EQ(one.added, two.added);
    ASSERT_EQ(one.writes.size(), two.writes.size());
    for (std::size_t i = 0; i < one.writes.size(); ++i) {
        EXPECT_EQ(one.writes[i].first, two.writes[i].first);
        EXPECT_EQ(one.writes[i].second, two.writes[i].second) << i;
    }
}

TEST(Deposit, DrapedLayerReadsNothingOutsideItsReadBox)
{
    // Buildup keeps a plan made beside others only if no voxel it read was written since: reads() must
    // hold every voxel the layer's flood, feet, rim taper and air march look at.
    const auto solid = scanned({test::sphere(0.2, openvdb::Vec3d(0.0))});
    const openvdb::Vec3d top(0.02, 0, 0.199);
    const DrapedLayer layer(*solid, *solid, top, 0.1, 15.0, 4.0 * kLayerVoxel);
    const DepositPlan plan = layer.plan(0.1, 0.8, 3.0 * kLayerVoxel);
    ASSERT_GT(plan.added, 1e-4);
    const openvdb::CoordBBox reads = layer.reads();
    // Every voxel of phi_D outside the box changed (nearer the surface, as a deposit leaves it), and
    // one inside: the first plan is made again bit for bit, the second not.
    auto changedOutside = solid->deepCopy();
    std::size_t outside = 0;
    for (auto it = changedOutside->tree().beginValueOn(); it; ++it) {
        if (!reads.isInside(it.getCoord())) it.setValue(0.8f * it.getValue()), ++outside;
    }
    ASSERT_GT(outside, 10000u);
    const DrapedLayer again(*changedOutside, *solid, top, 0.1, 15.0, 4.0 * kLayerVoxel);
    const DepositPlan same = again.plan(0.1, 0.8, 3.0 * kLayerVoxel);
    EXPECT_EQ(same.added, plan.added);
    ASSERT_EQ(same.writes.size(), plan.writes.size());
    for (std::size_t i = 0; i < plan.writes.size(); ++i) {
        ASSERT_EQ(same.writes[i].first, plan.writes[i].first);
        ASSERT_EQ(same.writes[i].second, plan.writes[i].second) << i;
    }
    auto changedInside = solid->deepCopy();
    changedInside->tree().setValue(openvdb::Coord::round(top / kLayerVoxel).offsetBy(0, 0, 1), -0.5f * float(kLayerVoxel));
    const DrapedLayer other(*changedInside, *solid, top, 0.1, 15.0, 4.0 * kLayerVoxel);
    EXPECT_NE(other.plan(0.1, 0.8, 3.0 * kLayerVoxel).added, plan.added);
}

TEST(Deposit, DrapedLayerWritesTheSameWhateverItsScratchLayout)
{
    // A 0.3 m layer on the sphere's shoulder: its air march crosses many blocks' faces, and the blocks
    // of a box whose corner is not a multiple of 8.
    const auto solid = scanned({test::sphere(0.2, openvdb::Vec3d(0.0))});
    const DrapedLayer layer(*solid, *solid, openvdb::Vec3d(0.1, 0.05, 0.167), 0.3, 15.0, 4.0 * kLayerVoxel);
    using Layout = DrapedLayer::ScratchLayout;
    const DepositPlan lines = layer.plan(0.3, 0.8, 3.0 * kLayerVoxel, Layout::ByLines);
    const DepositPlan blocks = layer.plan(0.3, 0.8, 3.0 * kLayerVoxel, Layout::ByBlocks);
    ASSERT_GT(lines.added, 1e-3);
    ASSERT_GT(lines.writes.size(), 10000u);
    EXPECT_EQ(lines.added, blocks.added);
    ASSERT_EQ(lines.writes.size(), blocks.writes.size());
    std::size_t differ = 0;
    for (std::size_t i = 0; i < lines.writes.size(); ++i) {
        differ += lines.writes[i].first != blocks.writes[i].first || lines.writes[i].second != blocks.writes[i].second;
    }
    EXPECT_EQ(differ, 0u);
}

// The taper's rounds in parallel take each queued voxel once, in slot order, and leave their bits all
// zero for the next layer's search; a voxel queued again while its round runs comes in the next.
TEST(Deposit, TaperRoundsTakeEachQueuedSlotOnceInOrder)
{
    TaperRounds rounds;
    rounds.begin(1000);
    for (std::size_t slot : {999u, 3u, 64u, 3u, 500u}) rounds.queue(slot);
    ASSERT_TRUE(rounds.next());
    EXPECT_EQ(rounds.range().begin(), 0u);
    EXPECT_EQ(rounds.range().end(), 1000u / 64 + 1);
    std::vector<std::size_t> taken;
    {
        TaperRounds::Queuer queuer(rounds);
        rounds.forEachTaken(rounds.range(), [&](std::size_t slot) {
            taken.push_back(slot);
            if (slot == 64) queuer.queue(500), queuer.queue(130), queuer.queue(130);
        });
    }
    EXPECT_EQ(taken, (std::vector<std::size_t>{3, 64, 500, 999}));
    ASSERT_TRUE(rounds.next());
    EXPECT_EQ(rounds.range().begin(), 130u / 64);
    EXPECT_EQ(rounds.range().end(), 500u / 64 + 1);
    taken.clear();
    rounds.forEachTaken(rounds.range(), [&](std::size_t slot) { taken.push_back(slot); });
    EXPECT_EQ(taken, (std::vector<std::size_t>{130, 500}));
    EXPECT_FALSE(rounds.next());
    taken.clear();
    rounds.forEachTaken(tbb::blocked_range<std::size_t>(0, 1000u / 64 + 1), [&](std::size_t slot) { taken.push_back(slot); });
    EXPECT_TRUE(taken.empty());
}

TEST(Deposit, DrapedLayerTapersTheSameWhateverItsScratchLayout)
{
    // The layer of DrapedLayerIsTheSameOnOneThreadAndTwo (1,150 rims start its taper) with the taper's
    // cells by z-lines and by blocks, on one thread (Dijkstra's search) and on two (parallel rounds):
    // the same writes bit for bit.
    const auto solid = scanned({test::sphere(0.2, openvdb::Vec3d(0.0))});
    using Layout = DrapedLayer::ScratchLayout;
    for (int threads : {1, 2}) {
        tbb::task_arena arena(threads);
        DepositPlan a, b;
        arena.execute([&] {
            const openvdb::Vec3d at(0.02, 0, 0.199);
            const DrapedLayer lines(*solid, *solid, at, 0.3, 15.0, 4.0 * kLayerVoxel, Layout::ByLines);
            const DrapedLayer blocks(*solid, *solid, at, 0.3, 15.0, 4.0 * kLayerVoxel, Layout::ByBlocks);
            a = lines.plan(0.3, 0.8, 3.0 * kLayerVoxel);
            b = blocks.plan(0.3, 0.8, 3.0 * kLayerVoxel);
        });
        ASSERT_GT(a.writes.size(), 10000u);
        EXPECT_EQ(a.added, b.added) << threads << " threads";
        ASSERT_EQ(a.writes.size(), b.writes.size()) << threads << " threads";
        std::size_t differ = 0;
        for (std::size_t i = 0; i < a.writes.size(); ++i) {
            differ += a.writes[i].first != b.writes[i].first || a.writes[i].second != b.writes[i].second;
        }
        EXPECT_EQ(differ, 0u) << threads << " threads";
    }
}

// The re-initialization's one-voxel face dilation (FaceDilation.h) must grow a mask exactly as
// OpenVDB's dilateActiveValues(NN_FACE): random voxels in a few leaves, many on leaves' faces and
// corners (negative coordinates too), and one leaf full.
TEST(Deposit, FaceDilationMatchesOpenVdbs)
{
    openvdb::MaskTree mine(false);
    std::uint64_t state = 12345;
    auto next = [&] { state = state * 6364136223846793005ull + 1442695040888963407ull; return int(state >> 33); };
    for (int i = 0; i < 3000; ++i) {
        const int span = i % 3 == 0 ? 40 : 17;
        openvdb::Coord ijk(next() % span - span / 2, next() % span - span / 2, next() % span - span / 2);
        if (i % 5 == 0) ijk[i % 3] = (ijk[i % 3] & ~7) | ((i / 5) % 2 ? 7 : 0);  // on a leaf's face
        mine.setValueOn(ijk);
    }
    for (int x = 64; x < 72; ++x)
        for (int y = 0; y < 8; ++y)
            for (int z = 0; z < 8; ++z) mine.setValueOn(openvdb::Coord(x, y, z));
    openvdb::MaskTree theirs(mine);
    const openvdb::Index64 before = mine.activeVoxelCount();
    dilateFacesOnce(mine);
    openvdb::tools::dilateActiveValues(theirs, 1, openvdb::tools::NN_FACE, openvdb::tools::IGNORE_TILES);
    ASSERT_GT(theirs.activeVoxelCount(), before + 1000);
    EXPECT_EQ(mine.activeVoxelCount(), theirs.activeVoxelCount());
    std::size_t differ = 0;
    for (auto it = theirs.cbeginValueOn(); it; ++it) differ += !mine.isValueOn(it.getCoord());
    EXPECT_EQ(differ, 0u);
}

TEST(Deposit, FootLimitsAgreeWithTheAngleOfReposeRule)
{
    // The identity the layer's feet use, against the rule it stands for (ShapeFunction::stableHeight and
    // the tangent of the slope the limit leaves), over the angles of repose the temperatures give and
    // past them (no slack at all at 85 degrees and more).
    for (const double aor : {30.0, 57.32, 74.62, 83.85, 86.0}) {
        const FootLimits limits(aor, 5.0);
        for (int i = 0; i <= 2000; ++i) {
            const double nz = -1.0 + i / 1000.0, theta = std::asin(nz) * 180.0 / M_PI;
            const double psi = std::min(theta - aor, 90.0 - aor - 5.0);
            const double slack = psi > 0.0 ? std::tan(psi * M_PI / 180.0) : 0.0;
            const auto [stable, mine] = limits.at(nz);
            ASSERT_NEAR(stable, ShapeFunction::stableHeight(1.0, theta, aor), 1e-9) << "aor " << aor << " nz " << nz;
            ASSERT_NEAR(mine, slack, 1e-9 * std::max(1.0, slack)) << "aor " << aor << " nz " << nz;
        }
    }
}

TEST(Deposit, CentralSlopeIsTheDifferenceOfSamplesAVoxelEitherSide)
{
    // centralSlope() against what it stands for, T(x + e_a) - T(x - e_a) with T the trilinear
    // interpolation, on a rough field (a smooth one plus noise) at points all round a cell, negative
    // coordinates too; and exactly twice the gradient of a linear field.
    struct Field
    {
        double (*phi)(const openvdb::Coord&);
        float getValue(const openvdb::Coord& ijk) const { return float(phi(ijk)); }
        void zRun(const openvdb::Coord& ijk, int n, float* out) const
        {
            for (int i = 0; i < n; ++i) out[i] = getValue(ijk.offsetBy(0, 0, i));
        }
        double trilinear(const openvdb::Vec3d& x) const
        {
            const openvdb::Coord ijk = openvdb::Coord::floor(x);
            const openvdb::Vec3d u = x - ijk.asVec3d();
            double sum = 0.0;
            for (int a = 0; a < 2; ++a)
                for (int b = 0; b < 2; ++b)
                    for (int c = 0; c < 2; ++c) {
                        sum += (a ? u[0] : 1 - u[0]) * (b ? u[1] : 1 - u[1]) * (c ? u[2] : 1 - u[2]) *
                               getValue(ijk.offsetBy(a, b, c));
                    }
            return sum;
        }
    };
    const Field rough{[](const openvdb::Coord& c) {
        const std::uint64_t h = (std::uint64_t(c[0] + 1000) * 73856093u) ^ (std::uint64_t(c[1] + 1000) * 19349663u) ^
                                (std::uint64_t(c[2] + 1000) * 83492791u);
        return 0.3 * c[0] - 0.7 * c[1] + 0.2 * c[2] + 0.05 * c[0] * c[2] + double(h % 1000) / 1000.0;
    }};
    const Field linear{[](const openvdb::Coord& c) { return 0.25 * c[0] - 0.5 * c[1] + 0.75 * c[2]; }};
    for (int i = 0; i < 500; ++i) {
        const openvdb::Vec3d x(-3.7 + 0.0173 * i, 2.1 - 0.0131 * i, -0.4 + 0.0097 * i);
        const openvdb::Vec3d mine = centralSlope(rough, x);
        for (int axis = 0; axis < 3; ++axis) {
            openvdb::Vec3d lo = x, hi = x;
            lo[axis] -= 1.0, hi[axis] += 1.0;
            EXPECT_NEAR(mine[axis], rough.trilinear(hi) - rough.trilinear(lo), 1e-5) << "axis " << axis << " at " << x;
        }
        const openvdb::Vec3d slope = centralSlope(linear, x);
        EXPECT_NEAR(slope[0], 0.5, 1e-6);
        EXPECT_NEAR(slope[1], -1.0, 1e-6);
        EXPECT_NEAR(slope[2], 1.5, 1e-6);
    }
}

TEST(Deposit, TreeOrderPacksKeysInTheOrderOfTheTreesTuples)
{
    // Coordinates about the origin (negative ones and root tiles either side) and, for the tuples'
    // own path, spread over more root tiles than 64-bit keys can hold.
    for (const int spread : {300, 9000, 1 << 28}) {
        std::vector<openvdb::Coord> coords;
        std::uint64_t s = 12345 + std::uint64_t(spread);
        auto next = [&] { s = s * 6364136223846793005ull + 1442695040888963407ull; return int((s >> 33) % std::uint64_t(spread)) - spread / 2; };
        for (int i = 0; i < 5000; ++i) coords.emplace_back(next(), next(), next());
        coords.push_back(coords[17]);  // a tie: by index, as the tuples' pairs are
        const std::vector<std::size_t> order = treeOrder(coords, [](const openvdb::Coord& c) { return c; });
        std::vector<std::pair<decltype(treeOrderKey(openvdb::Coord())), std::size_t>> expected;
        for (std::size_t i = 0; i < coords.size(); ++i) expected.emplace_back(treeOrderKey(coords[i]), i);
        std::sort(expected.begin(), expected.end());
        ASSERT_EQ(order.size(), expected.size());
        std::size_t differ = 0;
        for (std::size_t i = 0; i < order.size(); ++i) differ += order[i] != expected[i].second;
        EXPECT_EQ(differ, 0u) << "spread " << spread;
    }
    // The tuples are the tree's order: a leaf's voxels z fastest, then the next leaf along z.
    EXPECT_LT(treeOrderKey(openvdb::Coord(0, 0, 7)), treeOrderKey(openvdb::Coord(0, 1, 0)));
    EXPECT_LT(treeOrderKey(openvdb::Coord(7, 7, 7)), treeOrderKey(openvdb::Coord(0, 0, 8)));
    EXPECT_LT(treeOrderKey(openvdb::Coord(-1, 0, 0)), treeOrderKey(openvdb::Coord(0, 0, 0)));
}
