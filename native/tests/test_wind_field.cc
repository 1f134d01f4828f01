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
