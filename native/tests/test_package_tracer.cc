// Packages from the patch to a deposit (PackageTracer, Buildup): where they land in still air and in
// wind, that no move crosses a solid, that the frame's volumes balance, and that threads do not change
// the snow.
#include "PackageTracer.h"
#include "SurfaceProbe.h"
#include "TestMeshes.h"

#include "snow/AngleOfRepose.h"
#include "snow/Buildup.h"
#include "snow/Measure.h"
#include "snow/ScanConvert.h"
#include "snow/VdbFile.h"

#include <gtest/gtest.h>

#include <cmath>

using namespace snow;

namespace {

openvdb::FloatGrid::Ptr solidOf(std::vector<Mesh> meshes, double voxel, double radius)
{
    initializeOpenVdb();
    ScanOptions o;
    o.voxelSize = voxel;
    o.halfWidthVoxels = Simulation::requiredHalfWidth(radius, voxel);
    return scanConvert(meshes, o);
}

/// A ridge @a width wide and 10 cm deep along x from 0 to @a length, its top rising @a slopeDeg from
/// @a foot at x = 0.
Mesh risingRidge(double width, double length, double foot, double slopeDeg)
{
    Mesh m = test::box({0.0f, float(-width / 2), 0.0f}, {float(length), float(width / 2), 1.0f});
    for (auto& q : m.points) {
        const double top = foot + q.x() * std::tan(slopeDeg * M_PI / 180.0);
        q.z() = float(q.z() > 0.5f ? top : top - 0.1);
    }
    return m;
}

} // namespace

TEST(PackageTracer, HoldRestsAPackagePinnedInAKinkOfANarrowRidge)
{
    // A ridge too narrow for any deposit domain (2.5 voxels across its top) falling 10 degrees each way
    // into a kink: a package landing beside the kink slides into it, and each step downhill comes back
    // where the one before started. It rests there (the rule drapes it) instead of sliding to and fro
    // until it runs out of steps and is lost, as packages on the Figure 10 bunny's ear and the Figure 11
    // armadillo did.
    const double dx = 0.025, r = 0.05, slope = 10.0, width = 2.5 * dx;
    Mesh left = risingRidge(width, 0.6, 0.3, slope);
    for (auto& q : left.points) q.x() = -q.x();
    for (auto& quad : left.quads) std::swap(quad[1], quad[3]);  // mirrored: outward again
    const auto solid = solidOf({left, risingRidge(width, 0.6, 0.3, slope)}, dx, r);
    BuildupSettings s;
    s.radius = r;
    _internal::TraceContext c;
    c.surface = solid.get();
    c.solid = solid.get();
    c.settings = &s;
    c.angleOfRepose = angleOfRepose(s.temperature);
    c.voxelSize = dx;
    c.domain.lo = openvdb::Vec3d(-1.0, -1.0, -1.0);
    c.domain.hi = openvdb::Vec3d(1.0, 1.0, 0.0);
    const double x0 = 2.0 * dx;
    auto trace = [&](DepositDomain rule, int& steps, int stalls = 0) {
        s.depositDomain = rule;
        _internal::SurfaceProbe probe(*solid);
        _internal::Package p;
        p.stalls = stalls;
        p.position = openvdb::Vec3d(x0, 0.0, 0.3 + x0 * std::tan(slope * M_PI / 180.0) + r + 0.5 * dx);
        p.volume = 4.0 / 3.0 * M_PI * r * r * r;
        p.id = 1;
        const _internal::TraceOutcome o = _internal::tracePackage(p, c, probe);
        steps = p.steps;
        return o;
    };
    int steps = 0;
    const _internal::TraceOutcome o = trace(DepositDomain::Hold, steps);
    ASSERT_EQ(int(o.end), int(_internal::TraceOutcome::End::Deposit)) << "after " << steps << " steps";
    EXPECT_LT(steps, 20);  // not the 5,000 allowed
    EXPECT_NEAR(o.site.surfacePoint.x(), 0.0, 1.5 * dx);  // in the kink
    EXPECT_NEAR(o.site.surfacePoint.y(), 0.0, 0.5 * width);  // on the ridge
    EXPECT_NEAR(o.site.surfacePoint.z(), 0.3, 1.5 * dx);
    EXPECT_EQ(o.site.centre, o.site.surfacePoint);  // resting
    EXPECT_GT(o.skipped, 0);                        // no domain fitted on the way down
    // A chain whose deposits held almost nothing twice already is stuck there: it ends at once.
    const _internal::TraceOutcome stuck = trace(DepositDomain::Hold, steps, _internal::kHoldInwardStalls);
    EXPECT_EQ(int(stuck.end), int(_internal::TraceOutcome::End::OutOfSteps));
    EXPECT_LT(steps, 20);
    // The paper's rule is left as it was: no resting (the package slides to and fro, then off the side).
    const _internal::TraceOutcome literal = trace(DepositDomain::PackageSphere, steps);
    EXPECT_NE(int(literal.end), int(_internal::TraceOutcome::End::Deposit)) << "after " << steps << " steps";
    EXPECT_GT(steps, 40);
}

TEST(PackageTracer, LandsDisplacedByTheDriftOfAUniformWind)
{
    // A floor thinner than a wind cell holds no cell centre, so the wind stays uniform: the drift of a
    // package falling from height H at terminal speed vt in wind u is u H / vt.
    const double dx = 0.05, r = 0.05, vt = 1.0, u = 1.5, startZ = 3.0;
    const auto solid = solidOf({test::box({-10.0f, -3.0f, -0.02f}, {10.0f, 3.0f, 0.0f})}, dx, r);
    for (double speed : {0.0, u}) {
        BuildupSettings s;
        s.radius = r;
        s.terminalSpeed = vt;
        s.wind.speed = speed;
        s.wind.resolution = 32;
        Simulation sim(solid, s);
        const openvdb::Vec3d landed = sim.landingPoint({0.0, 0.0, startZ}, r);
        EXPECT_NEAR(landed.x(), speed * (startZ - landed.z()) / vt, dx) << "wind " << speed;
        EXPECT_NEAR(landed.y(), 0.0, 1e-6);
        EXPECT_NEAR(landed.z(), r, 0.25 * dx);  // the centre one radius above the floor
    }
}

TEST(PackageTracer, FrameKeepsItsVolumeAccountsAndNeverCrossesASolid)
{
    // A roof on two walls over a ground: the packages that hit the roof slide off past the walls.
    const auto solid = solidOf({test::box({-1.0f, -1.0f, -0.2f}, {1.0f, 1.0f, 0.0f}),
                                test::box({-0.4f, -0.6f, 0.0f}, {-0.3f, 0.6f, 0.5f}),
                                test::box({0.3f, -0.6f, 0.0f}, {0.4f, 0.6f, 0.5f}),
                                test::box({-0.45f, -0.6f, 0.5f}, {0.45f, 0.6f, 0.6f})},
                               0.025, 0.05);
    BuildupSettings s;
    s.radius = 0.05;
    s.snowfall = 0.03;
    s.seed = 3;
    Simulation sim(solid, s);
    const double start = levelSetVolume(*sim.surface());
    double added = 0.0;
    for (int frame = 0; frame < 2; ++frame) {
        const FrameStats f = sim.runFrame();
        EXPECT_EQ(f.crossings, 0);
        EXPECT_GT(f.deposits, 0);
        // What fell is deposited, carried out, or too small to trace: nothing else.
        EXPECT_NEAR(f.volumeDeposited + f.volumeLost + f.volumeDiscarded, f.volumeEmitted,
                    0.01 * f.volumeEmitted);
        added += f.volumeAdded;
    }
    EXPECT_NEAR(levelSetVolume(*sim.surface()) - start, added, 1e-9 + 1e-6 * added);
}

TEST(PackageTracer, SameSeedSameSnowOnOneThreadOrTwo)
{
    const auto solid = solidOf({test::box({-0.5f, -0.5f, -0.2f}, {0.5f, 0.5f, 0.0f}),
                                test::sphere(0.2, {0.0, 0.0, 0.25}, 24, 48)},
                               0.025, 0.05);
    BuildupSettings s;
    s.radius = 0.05;
    s.snowfall = 0.03;
    s.seed = 11;
    openvdb::FloatGrid::Ptr surfaces[2];
    for (int threads : {1, 2}) {
        setThreadCount(threads);
        Simulation sim(solid, s);
        sim.runFrame();
        surfaces[threads - 1] = sim.surface();
    }
    setThreadCount(0);
    std::size_t differing = 0;
    for (auto it = surfaces[0]->tree().cbeginValueOn(); it; ++it) {
        if (surfaces[1]->tree().getValue(it.getCoord()) != *it) ++differing;
    }
    EXPECT_EQ(surfaces[0]->tree().activeVoxelCount(), surfaces[1]->tree().activeVoxelCount());
    EXPECT_EQ(differing, 0u);
}
