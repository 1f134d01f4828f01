// Packages from the patch to a deposit (PackageTracer, Buildup): where they land in still air and in
// wind, that no move crosses a solid, that the frame's volumes balance, and that threads do not change
// the snow.
#include "TestMeshes.h"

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

} // namespace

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
