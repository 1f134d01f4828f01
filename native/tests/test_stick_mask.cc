#include "TestMeshes.h"

#include "snow/Error.h"
#include "snow/ScanConvert.h"
#include "snow/StickMask.h"

#include <gtest/gtest.h>

using namespace snow;
using openvdb::Vec3d;

namespace {

constexpr double kDx = 0.05;

openvdb::FloatGrid::Ptr solidOf(const std::vector<Mesh>& meshes)
{
    ScanOptions o;
    o.voxelSize = kDx;
    return scanConvert(meshes, o);
}

Mesh topless(Mesh m)  // snow does not stick on the top face (the last quad of test::box)
{
    m.sticks.assign(m.quads.size(), 1);
    m.sticks.back() = 0;
    return m;
}

} // namespace

TEST(StickMask, NoneWhenEveryFaceSticks)
{
    Mesh plain = test::box({0, 0, 0}, {1, 1, 1});
    EXPECT_FALSE(anyNonSticking({plain}));
    EXPECT_EQ(buildNoStickMask({plain}, kDx), nullptr);
    plain.sticks.assign(6, 1);  // listed, all sticking: still nothing to look up
    EXPECT_EQ(buildNoStickMask({plain}, kDx), nullptr);
}

TEST(StickMask, ANonStickingTopShedsOnlyOnItsBareSurface)
{
    const std::vector<Mesh> meshes{topless(test::box({0, 0, 0}, {1, 1, 1}))};
    const auto mask = buildNoStickMask(meshes, kDx);
    ASSERT_NE(mask, nullptr);
    EXPECT_EQ(mask->getName(), "no_stick");
    const auto solid = solidOf(meshes);
    EXPECT_FALSE(sticksAt(*mask, *solid, Vec3d(0.5, 0.5, 1.0)));               // the bare top
    EXPECT_FALSE(sticksAt(*mask, *solid, Vec3d(0.5, 0.5, 1.0 + 0.8 * kDx)));    // under a voxel of snow
    EXPECT_TRUE(sticksAt(*mask, *solid, Vec3d(0.5, 0.5, 1.0 + 2.0 * kDx)));     // snow on snow
    EXPECT_TRUE(sticksAt(*mask, *solid, Vec3d(0.5, 0.5, 0.0)));                 // the bottom sticks
    EXPECT_TRUE(sticksAt(*mask, *solid, Vec3d(0.0, 0.5, 0.5)));                 // so do the sides
    EXPECT_TRUE(sticksAt(*mask, *solid, Vec3d(0.5, 0.5, 1.0 + 10.0 * kDx)));    // far above: not in the mask
}

TEST(StickMask, TheNearestFaceDecidesAcrossMeshes)
{
    // A block box standing on receiving ground: at the box's foot the ground is nearer and holds snow.
    Mesh ground = test::box({-1, -1, -0.2f}, {2, 2, 0});
    ground.name = "ground";
    Mesh block = test::box({0, 0, 0}, {1, 1, 1});
    block.name = "block";
    block.sticks.assign(6, 0);
    const std::vector<Mesh> meshes{ground, block};
    const auto mask = buildNoStickMask(meshes, kDx);
    ASSERT_NE(mask, nullptr);
    const auto solid = solidOf(meshes);
    EXPECT_TRUE(sticksAt(*mask, *solid, Vec3d(-2.0 * kDx, 0.5, 0.0)));  // ground, two voxels from the box
    EXPECT_FALSE(sticksAt(*mask, *solid, Vec3d(0.5, 0.5, 1.0)));        // the box's top
    EXPECT_FALSE(sticksAt(*mask, *solid, Vec3d(-0.0, 0.5, 0.5)));       // its side
}

TEST(StickMask, ASticksListOfTheWrongLengthIsRefused)
{
    Mesh m = test::box({0, 0, 0}, {1, 1, 1});
    m.sticks.assign(5, 1);
    EXPECT_THROW(validateMesh(m), InvalidInput);
    EXPECT_THROW(buildNoStickMask({m}, kDx), InvalidInput);
    EXPECT_THROW(buildNoStickMask({topless(test::box({0, 0, 0}, {1, 1, 1}))}, 0.0), InvalidInput);
}
