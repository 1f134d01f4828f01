// The coarse collision field (CollisionField.h) and the probe that reads it past phi_D's narrow band:
// the distances it gives where the band has only its background, the contact it lets a package make,
// and that snow it has not seen yet cannot let a package through.
#include "CollisionField.h"
#include "Package.h"
#include "PackageTracer.h"
#include "SurfaceProbe.h"

#include "snow/Buildup.h"

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <gtest/gtest.h>

#include <cmath>

using namespace snow;
using namespace snow::_internal;
using openvdb::Vec3d;

namespace {

constexpr double kDx = 0.02, kRadius = 0.29;  // 14.5 voxels: past the 8-voxel band
const Vec3d kCentre(0.01, -0.02, 0.03);      // off the voxel lattice
constexpr double kBall = 1.0;

openvdb::FloatGrid::Ptr ball(double halfWidth)
{
    openvdb::initialize();
    return openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(float(kBall), openvdb::Vec3f(kCentre), float(kDx),
                                                                   float(halfWidth));
}

/// Points at distance @a d from the ball's surface (negative: inside), spread over its directions.
std::vector<Vec3d> shellAt(double d)
{
    std::vector<Vec3d> points;
    Random random(7);
    for (int i = 0; i < 400; ++i) {
        const double z = 2.0 * random.uniform() - 1.0, a = 2.0 * M_PI * random.uniform();
        const double s = std::sqrt(1.0 - z * z);
        points.push_back(kCentre + Vec3d(s * std::cos(a), s * std::sin(a), z) * (kBall + d));
    }
    return points;
}

} // namespace

TEST(CollisionField, IsNeededOnlyWhereTheBandIsNarrowerThanTheContactTest)
{
    EXPECT_EQ(Simulation::requiredHalfWidth(kRadius, kDx), kFineBandVoxels);
    EXPECT_EQ(Simulation::requiredHalfWidth(0.05, kDx), 5.0);  // r / dx + 2: the band reads it all
    EXPECT_TRUE(CollisionField::neededFor(*ball(kFineBandVoxels), kRadius));
    EXPECT_FALSE(CollisionField::neededFor(*ball(std::ceil(kRadius / kDx) + 2.0), kRadius));
    EXPECT_FALSE(CollisionField::neededFor(*ball(kFineBandVoxels), 0.05));
}

TEST(CollisionField, ReadsDistancesPastTheFineBand)
{
    const auto fine = ball(kFineBandVoxels);
    const auto field = CollisionField::build(*fine, kRadius);
    const double h = field->grid().voxelSize()[0];
    EXPECT_NEAR(h, kMaxCoarsening * kDx, 1e-6);
    SurfaceProbe alone(*fine), probe(*fine, field.get());
    // From inside the fine band, where it is the fine band's own value, out to the contact test's reach
    // (r), outside the ball and in it: within an eighth of a coarse voxel (half a fine one), its gradient
    // within 3.5 degrees outside, and never nearer the surface than the fine band says (its clamped value
    // is a lower bound of the distance). The sweep starts from the fine band's trusted width, 7 voxels
    // (1.75 coarse ones): 0.115 h and 3.0 degrees here; from a 10-voxel band's 9, 0.087 h and 2.7.
    double worst = 0.0, worstAngle = 0.0;
    for (double d : {-0.25, -0.2, -0.15, 0.05, 0.15, 0.2, 0.25, 0.28}) {
        for (const Vec3d& p : shellAt(d)) {
            const double phi = probe.value(p), fine = alone.value(p);
            worst = std::max(worst, std::abs(phi - d));
            ASSERT_TRUE(d > 0.0 ? phi >= fine - 1e-6 : phi <= fine + 1e-6) << d;
            Vec3d g;
            probe.valueAndGradient(p, g);
            const double angle = std::acos(std::min(1.0, g.unit().dot((p - kCentre).unit()))) * 180.0 / M_PI;
            // Inside, where the characteristics converge, fast sweeping's gradients are off by up to 4
            // degrees; only a buried package's way out reads them, by sign.
            if (d > 0.0) worstAngle = std::max(worstAngle, angle);
        }
    }
    EXPECT_LT(worst, 0.125 * h);
    EXPECT_LT(worstAngle, 3.5);
    // Without the field the band reads its background there: what the contact test could not use.
    EXPECT_NEAR(alone.value(shellAt(0.28).front()), kFineBandVoxels * kDx, 1e-6);
}

TEST(CollisionField, ClosestPointsFromPastTheBandReachTheSurface)
{
    const auto fine = ball(kFineBandVoxels);
    const auto field = CollisionField::build(*fine, kRadius);
    SurfaceProbe probe(*fine, field.get());
    for (Vec3d x : shellAt(0.28)) {
        Vec3d n;
        const Vec3d from = x;
        ASSERT_TRUE(probe.closestPoint(x, n));
        EXPECT_NEAR((x - kCentre).length(), kBall, 0.01 * kDx);
        EXPECT_GT(n.dot((from - kCentre).unit()), std::cos(2.0 * M_PI / 180.0));
    }
}

TEST(CollisionField, LandsAPackageWhereTheWideBandDoes)
{
    // The centre of a package dropped over the ball stops a radius from it (less the last step, a
    // quarter voxel at least), where it stops with a band of r/dx + 2: within 0.6 voxels where it grazes
    // the ball (0.53 at x = 1.1, its contact a quarter voxel nearer; 0.04 from straight above).
    BuildupSettings s;
    s.radius = kRadius;
    Simulation wide(ball(std::ceil(kRadius / kDx) + 2.0), s), narrow(ball(kFineBandVoxels), s);
    for (double x : {0.0, 0.4, 0.8, 1.1}) {
        const Vec3d start = kCentre + Vec3d(x, 0.0, 3.0);
        const Vec3d a = wide.landingPoint(start, kRadius), b = narrow.landingPoint(start, kRadius);
        EXPECT_NEAR((b - kCentre).length(), kBall + kRadius, 0.5 * kDx) << "x " << x;
        EXPECT_NEAR((b - a).length(), 0.0, 0.6 * kDx) << "x " << x;
    }
}

TEST(CollisionField, SnowItHasNotSeenCannotLetAPackageThrough)
{
    // The field is built on the bare ball; then a 0.5 m cap of snow, higher than a package is wide,
    // grows on top. A package falling onto it reads distances to the bare ball on the coarse field,
    // which overstate them by the cap's height: a step of phi - r from there would end 0.2 m deep in the
    // cap. Its steps stay shorter than the fine band's trusted width, so it meets the band round the
    // cap and stops there, outside the snow.
    auto fine = ball(kFineBandVoxels);
    const auto field = CollisionField::build(*fine, kRadius);
    auto cap = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(0.5f, openvdb::Vec3f(kCentre + Vec3d(0, 0, 1.0)),
                                                                       float(kDx), float(kFineBandVoxels));
    openvdb::tools::csgUnion(*fine, *cap);
    const Vec3d top = kCentre + Vec3d(0, 0, 1.5);  // the snow's highest point
    BuildupSettings s;
    s.radius = kRadius;
    TraceContext c;
    c.surface = fine.get();
    c.coarse = field.get();
    c.settings = &s;
    c.voxelSize = kDx;
    c.domain.lo = Vec3d(-10.0);
    c.domain.hi = Vec3d(10.0);
    SurfaceProbe probe(*fine, field.get());
    Random random(3);
    Package p;
    p.position = top + Vec3d(0.0, 0.0, 2.0);
    p.volume = 4.0 / 3.0 * M_PI * std::pow(kRadius, 3);
    Vec3d velocity(0.0, 0.0, -s.terminalSpeed);
    ASSERT_TRUE(fallUntilContact(p, velocity, c, probe, random));
    const double above = p.position.z() - top.z();
    EXPECT_GT(above, 0.0);  // outside the snow, within the fine band round it
    EXPECT_LT(above, field->trust());
}

TEST(CollisionField, AProbeRecordsEveryFineVoxelItReads)
{
    // A deposit's plan is kept only if nothing it read was written since (Buildup.cc): the probe's record
    // must hold every voxel of phi_D its queries read, those made from past the band included.
    const auto fine = ball(kFineBandVoxels);
    const auto field = CollisionField::build(*fine, kRadius);
    std::vector<Vec3d> from;  // over the ball's top: the rest of phi_D is never read
    for (const Vec3d& x : shellAt(0.28)) {
        if (x.z() - kCentre.z() > 0.9 * (kBall + 0.28)) from.push_back(x);
    }
    ASSERT_GT(from.size(), 10u);
    auto query = [&](const openvdb::FloatGrid& grid, openvdb::CoordBBox* reads) {
        SurfaceProbe probe(grid, field.get());
        probe.recordReads(reads);
        std::vector<double> out;
        for (Vec3d x : from) {
            Vec3d n;
            out.push_back(probe.value(x));
            out.push_back(probe.closestPoint(x, n) ? x.x() + x.y() + x.z() + n.z() : 1e30);
        }
        return out;
    };
    openvdb::CoordBBox reads;
    const std::vector<double> first = query(*fine, &reads);
    ASSERT_FALSE(reads.empty());
    auto changed = fine->deepCopy();
    std::size_t outside = 0;
    for (auto it = changed->tree().beginValueOn(); it; ++it) {
        if (!reads.isInside(it.getCoord())) it.setValue(0.9f * it.getValue()), ++outside;
    }
    ASSERT_GT(outside, 1000u);
    EXPECT_EQ(query(*changed, nullptr), first);
}
