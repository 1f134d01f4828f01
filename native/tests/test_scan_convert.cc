#include "TestMeshes.h"

#include "snow/DualLevelSet.h"
#include "snow/Error.h"
#include "snow/Measure.h"
#include "snow/ScanConvert.h"
#include "snow/VdbFile.h"

#include <openvdb/tools/Statistics.h>

#include <gtest/gtest.h>

#include <set>
#include <vector>

using namespace snow;

namespace {

float at(const openvdb::FloatGrid& g, const openvdb::Vec3d& p)
{
    float v;
    sampleWorld(g, &p, 1, &v);
    return v;
}

ScanOptions options(double voxel)
{
    ScanOptions o;
    o.voxelSize = voxel;
    return o;
}

} // namespace

TEST(ScanConvert, SphereSignsDistancesAndVolume)
{
    initializeOpenVdb();
    const auto grid = scanConvert({test::sphere(1.0, {0, 0, 0}, 96, 192)}, options(0.02));
    EXPECT_EQ(grid->getGridClass(), openvdb::GRID_LEVEL_SET);
    EXPECT_EQ(grid->getName(), "solid");
    EXPECT_LT(at(*grid, {0.97, 0, 0}), 0.0f);
    EXPECT_GT(at(*grid, {1.03, 0, 0}), 0.0f);
    EXPECT_NEAR(at(*grid, {0, 0, 1.03}), 0.03, 0.004);
    EXPECT_NEAR(levelSetVolume(*grid), 4.0 / 3.0 * M_PI, 0.01 * 4.0 / 3.0 * M_PI);
}

// A 1 x 1 m square at z = 0 made of two triangles; flipped: wound clockwise seen from above; mixed: one
// triangle each way, which no orientation makes consistent.
static Mesh square(bool flipped, bool mixed)
{
    Mesh m;
    m.name = "square";
    m.points = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
    m.triangles = {{0, 1, 2}, {0, 2, 3}};
    if (flipped) m.triangles = {{2, 1, 0}, {3, 2, 0}};
    if (mixed) m.triangles = {{0, 1, 2}, {3, 2, 0}};
    return m;
}

TEST(ScanConvert, OpenSheetIsSolidifiedBelowItsSurface)
{
    initializeOpenVdb();
    const auto o = options(0.05);
    for (bool flipped : {false, true}) {
        const auto grid = scanConvert({square(flipped, false)}, o);
        // The top stays on the sheet; the solid reaches solidifyVoxels below it.
        EXPECT_NEAR(at(*grid, {0.5, 0.5, 0.1}), 0.1, 0.005) << "flipped " << flipped;
        EXPECT_LT(at(*grid, {0.5, 0.5, -0.075}), -0.05) << "flipped " << flipped;
        EXPECT_NEAR(at(*grid, {0.5, 0.5, -0.25}), 0.25 - o.solidifyVoxels * o.voxelSize, 0.005);
    }
}

TEST(ScanConvert, SheetThatCannotBeOrientedGetsAShell)
{
    initializeOpenVdb();
    const auto o = options(0.05);
    const auto grid = scanConvert({square(false, true)}, o);
    EXPECT_NEAR(at(*grid, {0.5, 0.5, 0.1}), 0.1 - o.shellOffsetVoxels * o.voxelSize, 0.005);
    EXPECT_NEAR(at(*grid, {0.5, 0.5, -0.1}), 0.1 - o.shellOffsetVoxels * o.voxelSize, 0.005);
}

TEST(ScanConvert, OpenBoxIsWrappedInAShellWithCorrectSigns)
{
    initializeOpenVdb();
    auto o = options(0.05);
    o.openMeshes = OpenMeshPolicy::CloseShell;
    const auto grid = scanConvert({test::box({0, 0, 0}, {1, 1, 1}, true)}, o);
    // The inside of an open box is outside the shell: the centre must read positive.
    EXPECT_GT(at(*grid, {0.5, 0.5, 0.5}), 0.0f);
    // On a wall the shell is 2 * offset thick: inside the wall, negative.
    EXPECT_LT(at(*grid, {0.0, 0.5, 0.5}), 0.0f);
    EXPECT_NEAR(at(*grid, {-0.2, 0.5, 0.5}), 0.2 - o.voxelSize * o.shellOffsetVoxels, 0.02);
}

TEST(ScanConvert, OpenMeshRefusedWhenAsked)
{
    auto o = options(0.05);
    o.openMeshes = OpenMeshPolicy::Refuse;
    try {
        scanConvert({test::box({0, 0, 0}, {1, 1, 1}, true)}, o);
        FAIL() << "open mesh accepted";
    } catch (const InvalidInput& e) {
        EXPECT_NE(std::string(e.what()).find("'open_box' is not closed"), std::string::npos) << e.what();
    }
}

TEST(ScanConvert, OverlappingObjectsUnion)
{
    initializeOpenVdb();
    const auto grid = scanConvert({test::box({0, 0, 0}, {1, 1, 1}), test::box({0.5, 0, 0}, {1.5, 1, 1})},
                                  options(0.05));
    EXPECT_NEAR(levelSetVolume(*grid), 1.5, 0.015);
    EXPECT_LT(at(*grid, {0.75, 0.5, 0.5}), 0.0f);
}

TEST(ScanConvert, MemoryBudgetNamesEstimateAndLimit)
{
    auto o = options(0.0005);
    o.memoryBudgetBytes = std::size_t(1) << 30;
    try {
        scanConvert({test::box({0, 0, 0}, {1, 1, 1})}, o);
        FAIL() << "budget not enforced";
    } catch (const ResourceLimit& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find("GiB"), std::string::npos);
        EXPECT_NE(what.find("1.00 GiB"), std::string::npos) << what;
    }
}

TEST(ScanConvert, BadVoxelSize)
{
    EXPECT_THROW(scanConvert({test::box({0, 0, 0}, {1, 1, 1})}, options(0.0)), InvalidInput);
    EXPECT_THROW(scanConvert({test::box({0, 0, 0}, {1, 1, 1})}, options(-1.0)), InvalidInput);
    EXPECT_THROW(scanConvert({}, options(0.1)), InvalidInput);
}

TEST(ScanConvert, CancelStops)
{
    Interrupter interrupter;
    interrupter.cancel();
    EXPECT_THROW(scanConvert({test::box({0, 0, 0}, {1, 1, 1})}, options(0.05), &interrupter), Cancelled);
}

// Records every percentage the conversion reports, as the add-on's progress bar reads them.
class RecordingInterrupter : public Interrupter
{
public:
    bool wasInterrupted(int percent = -1) override
    {
        if (percent >= 0) reported.push_back(percent);
        return Interrupter::wasInterrupted(percent);
    }
    std::vector<int> reported;
};

TEST(ScanConvert, ProgressOfSeveralMeshesOnlyGrows)
{
    initializeOpenVdb();
    // A closed box, an open sheet (solidified) and an open box (a shell: two OpenVDB tools, each
    // reporting 0..100 again): the overall percentage must still only grow, and end at 100.
    auto o = options(0.05);
    o.openMeshes = OpenMeshPolicy::CloseShell;
    RecordingInterrupter interrupter;
    scanConvert({test::box({0, 0, 0}, {1, 1, 1}), test::box({2, 0, 0}, {3, 1, 1}, true),
                 test::box({0, 2, 0}, {2, 4, 1})}, o, &interrupter);
    ASSERT_GE(interrupter.reported.size(), 10u);
    for (std::size_t i = 1; i < interrupter.reported.size(); ++i) {
        EXPECT_GE(interrupter.reported[i], interrupter.reported[i - 1]) << "report " << i;
    }
    EXPECT_EQ(interrupter.reported.back(), 100);
    EXPECT_EQ(interrupter.percent(), 100);
    // Each mesh moves it: more than a handful of distinct values between 0 and 100.
    std::set<int> distinct(interrupter.reported.begin(), interrupter.reported.end());
    EXPECT_GE(distinct.size(), 8u);
}

TEST(DualLevelSet, SnowLayerStartsEmpty)
{
    initializeOpenVdb();
    DualLevelSet dual(scanConvert({test::box({0, 0, 0}, {1, 1, 1})}, options(0.05)));
    EXPECT_EQ(dual.surface()->getName(), "surface");
    EXPECT_NE(dual.surface().get(), dual.solid().get());
    const auto snow = dual.snowLayer();
    EXPECT_GE(openvdb::tools::minMax(snow->tree()).min(), 0.0f);  // nothing inside: no snow yet
}
