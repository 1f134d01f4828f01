// WindField in C++: the schema's checks of its settings, and the free-slip boundary around a solid.
#include "TestMeshes.h"

#include "snow/Error.h"
#include "snow/ScanConvert.h"
#include "snow/WindField.h"

#include <gtest/gtest.h>

using namespace snow;

TEST(WindField, SettingsOutOfRangeAreRefusedNamingTheSetting)
{
    WindSettings w;
    w.speed = 1.0;
    w.tolerance = 0.0;  // would never converge
    const openvdb::BBoxd scene(openvdb::Vec3d(-1.0), openvdb::Vec3d(1.0));
    try {
        WindField field(scene, w);
        FAIL() << "a tolerance of 0 was accepted";
    } catch (const InvalidInput& e) {
        EXPECT_NE(std::string(e.what()).find("setting 'wind_tolerance' is 0 but must be on [0.0001, 1]"),
                  std::string::npos) << e.what();
    }
}

TEST(WindField, NoAirPassesAClosedFaceAndTheFlowIsDivergenceFree)
{
    ScanOptions o;
    o.voxelSize = 0.05;
    o.halfWidthVoxels = 3.0;
    const openvdb::FloatGrid::Ptr solid =
        scanConvert({test::box({-0.3f, -0.3f, 0.0f}, {0.3f, 0.3f, 0.5f})}, o);
    WindSettings w;
    w.speed = 2.0;
    w.resolution = 24;
    WindField field(WindField::sceneBounds(*solid), w);
    EXPECT_TRUE(field.classify(*solid));
    field.solve();
    EXPECT_LT(field.maxClosedFaceFlux(), 1e-6);
    EXPECT_LT(field.maxDivergence(), 1e-3);
}

TEST(WindField, CountsTheShareOfCellsChangedSinceTheLastSolve)
{
    // Simulation re-solves only once this share passes kWindResolveShare: it must count every change
    // since the last solve, across classifications, and start again at 0 after a solve.
    ScanOptions o;
    o.voxelSize = 0.05;
    o.halfWidthVoxels = 3.0;
    const auto block = test::box({-0.3f, -0.3f, 0.0f}, {0.3f, 0.3f, 0.5f});
    const openvdb::FloatGrid::Ptr solid = scanConvert({block}, o);
    WindSettings w;
    w.speed = 2.0;
    w.resolution = 24;
    WindField field(WindField::sceneBounds(*solid), w);
    field.classify(*solid);
    EXPECT_GT(field.unsolvedShare(), 0.0);
    field.solve();
    EXPECT_EQ(field.unsolvedShare(), 0.0);
    EXPECT_FALSE(field.classify(*solid));  // the same solid: nothing changed
    EXPECT_EQ(field.unsolvedShare(), 0.0);
    // A lump on the roof changes a few cells; a second one adds to the count.
    const openvdb::FloatGrid::Ptr lump = scanConvert({block, test::box({-0.1f, -0.1f, 0.5f}, {0.1f, 0.1f, 0.6f})}, o);
    EXPECT_TRUE(field.classify(*lump));
    const double one = field.unsolvedShare();
    EXPECT_GT(one, 0.0);
    EXPECT_LT(one, 0.05);
    const openvdb::FloatGrid::Ptr two = scanConvert({block, test::box({-0.1f, -0.1f, 0.5f}, {0.1f, 0.1f, 0.6f}),
                                                     test::box({0.1f, 0.1f, 0.5f}, {0.3f, 0.3f, 0.7f})}, o);
    EXPECT_TRUE(field.classify(*two));
    EXPECT_GT(field.unsolvedShare(), one);
    // A resumed run carries the count on, so it re-solves in the same frames as an uninterrupted one.
    WindField resumed(WindField::sceneBounds(*solid), w);
    resumed.importState(field.exportState());
    EXPECT_EQ(resumed.unsolvedShare(), field.unsolvedShare());
    field.solve();
    EXPECT_EQ(field.unsolvedShare(), 0.0);
}
