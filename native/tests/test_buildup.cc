#include "snow/AngleOfRepose.h"
#include "snow/Error.h"
#include "snow/ShapeFunction.h"

#include <gtest/gtest.h>

using namespace snow;

TEST(AngleOfRepose, CheckValuesFromTheNotes)
{
    EXPECT_NEAR(angleOfRepose(0.0), 0.0, 1e-9);
    EXPECT_NEAR(angleOfRepose(-2.0), 6.151, 1e-3);
    EXPECT_NEAR(angleOfRepose(-8.0), 24.604, 1e-3);
    EXPECT_NEAR(angleOfRepose(-8.5), 26.142, 1e-3);
    EXPECT_NEAR(angleOfRepose(-8.5 - 1e-9), 26.142, 1e-3);
    EXPECT_NEAR(angleOfRepose(-20.0), 34.491, 1e-3);
    EXPECT_NEAR(angleOfRepose(-35.0), 37.072, 1e-3);
    EXPECT_THROW(angleOfRepose(0.5), InvalidInput);
    EXPECT_THROW(angleOfRepose(-36.0), InvalidInput);
}

TEST(AngleOfRepose, SurfaceAngleConvention)
{
    EXPECT_NEAR(surfaceAngle(1.0), 90.0, 1e-9);   // flat ground
    EXPECT_NEAR(surfaceAngle(0.0), 0.0, 1e-9);    // vertical wall
    EXPECT_LT(surfaceAngle(-0.5), 0.0);           // overhang
    EXPECT_TRUE(isStable(surfaceAngle(1.0), angleOfRepose(-5.0)));
    EXPECT_FALSE(isStable(surfaceAngle(0.1), angleOfRepose(-5.0)));
}

TEST(ShapeFunction, VolumeMatchesTheIntegral)
{
    const ShapeFunction f{0.1, 0.06, 0.8};
    const int n = 200000;
    double integral = 0.0;
    for (int i = 0; i < n; ++i) {
        const double d = (i + 0.5) * f.r / n;
        integral += 2.0 * M_PI * d * f(d) * (f.r / n);
    }
    EXPECT_NEAR(f.volume(), integral, 1e-9 * f.volume() + 1e-12);
    EXPECT_NEAR(ShapeFunction::volumeFactor(0.8), 0.290667, 1e-6);
    EXPECT_NEAR(ShapeFunction::volumeFactor(0.0), 1.0 / 3.0, 1e-12);
}

TEST(ShapeFunction, PartsJoinSmoothlyAndHeightClamps)
{
    const ShapeFunction f{1.0, 0.5, 0.8};
    EXPECT_NEAR(f(0.8 - 1e-9), f(0.8 + 1e-9), 1e-8);
    EXPECT_NEAR(f.slope(0.8 - 1e-9), f.slope(0.8 + 1e-9), 1e-8);
    EXPECT_EQ(f(1.5), 0.0);
    EXPECT_DOUBLE_EQ(ShapeFunction::stableHeight(0.1, 90.0, 15.0), 0.1);
    EXPECT_NEAR(ShapeFunction::stableHeight(0.1, 40.0, 20.0), 0.1 * std::tan(20.0 * M_PI / 180.0), 1e-12);
    EXPECT_EQ(ShapeFunction::stableHeight(0.1, 10.0, 20.0), 0.0);
}
