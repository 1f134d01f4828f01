#include "TestMeshes.h"

#include "snow/Error.h"

#include <gtest/gtest.h>

#include <limits>

using namespace snow;

TEST(Mesh, ClosedBoxHasNoBoundary)
{
    const auto t = analyzeTopology(test::box({0, 0, 0}, {1, 1, 1}));
    EXPECT_EQ(t.edges, 12u);
    EXPECT_EQ(t.boundaryEdges, 0u);
    EXPECT_TRUE(t.closed());
}

TEST(Mesh, OpenBoxReportsItsHole)
{
    const auto t = analyzeTopology(test::box({0, 0, 0}, {1, 1, 1}, true));
    EXPECT_EQ(t.boundaryEdges, 4u);
    EXPECT_FALSE(t.closed());
}

TEST(Mesh, SphereIsClosed)
{
    EXPECT_TRUE(analyzeTopology(test::sphere(1.0, {0, 0, 0})).closed());
}

TEST(Mesh, NonManifoldEdgeIsFound)
{
    Mesh m = test::box({0, 0, 0}, {1, 1, 1});
    m.points.emplace_back(0.5f, -1.0f, 0.0f);
    m.triangles.emplace_back(0, 1, openvdb::Index32(m.points.size() - 1));  // a fin on edge 0-1
    const auto t = analyzeTopology(m);
    EXPECT_EQ(t.nonManifoldEdges, 1u);
}

TEST(Mesh, AreaOfUnitBox)
{
    EXPECT_NEAR(surfaceArea(test::box({0, 0, 0}, {1, 2, 3})), 2 * (2 + 3 + 6), 1e-9);
}

TEST(Mesh, BadInputNamesTheMesh)
{
    Mesh m = test::box({0, 0, 0}, {1, 1, 1});
    m.points[3][1] = std::numeric_limits<float>::quiet_NaN();
    try {
        validateMesh(m);
        FAIL() << "NaN accepted";
    } catch (const InvalidInput& e) {
        EXPECT_NE(std::string(e.what()).find("'box'"), std::string::npos);
        EXPECT_NE(std::string(e.what()).find("NaN"), std::string::npos);
    }
    Mesh bad = test::box({0, 0, 0}, {1, 1, 1});
    bad.quads[0][2] = 99;
    EXPECT_THROW(validateMesh(bad), InvalidInput);
    EXPECT_THROW(validateMesh(Mesh{"empty", {}, {}, {}}), InvalidInput);
}
