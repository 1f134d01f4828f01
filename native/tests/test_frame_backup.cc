// A frame run on phi_D itself (LeafBackup, Simulation::runFrame): a cancel at any point puts phi_D back
// as it was, value for value; the frame then run whole is the one a fresh run makes; a held surface() is
// never changed.
#include "LeafBackup.h"
#include "TestMeshes.h"

#include "snow/Buildup.h"
#include "snow/Error.h"
#include "snow/ScanConvert.h"
#include "snow/VdbFile.h"

#include <openvdb/tools/LevelSetSphere.h>
#include <openvdb/tools/Prune.h>

#include <gtest/gtest.h>

#include <string>

using namespace snow;
using snow::_internal::LeafBackup;

namespace {

std::string coordText(const openvdb::Coord& ijk)
{
    return std::to_string(ijk[0]) + " " + std::to_string(ijk[1]) + " " + std::to_string(ijk[2]);
}

/// Where two grids differ in a value or an active state ("" where nowhere): every voxel of either's
/// leaves, and a lattice through their tiles.
std::string firstDifference(const openvdb::FloatGrid& a, const openvdb::FloatGrid& b)
{
    auto ca = a.getConstAccessor();
    auto cb = b.getConstAccessor();
    auto differs = [&](const openvdb::Coord& ijk) {
        return ca.getValue(ijk) != cb.getValue(ijk) || ca.isValueOn(ijk) != cb.isValueOn(ijk);
    };
    for (const openvdb::FloatGrid* g : {&a, &b}) {
        for (auto leaf = g->tree().cbeginLeaf(); leaf; ++leaf) {
            for (auto it = leaf->beginValueAll(); it; ++it) {
                if (differs(it.getCoord())) return "voxel " + coordText(it.getCoord());
            }
        }
    }
    openvdb::CoordBBox box = a.evalActiveVoxelBoundingBox();
    box.expand(b.evalActiveVoxelBoundingBox());
    box.expand(16);
    for (auto it = box.begin(); it; ++it) {
        const openvdb::Coord ijk = *it;
        if (((ijk[0] | ijk[1] | ijk[2]) & 3) == 0 && differs(ijk)) return "voxel " + coordText(ijk);
    }
    return "";
}

/// Canceled at its @a n-th check (from any thread); with @a sim set, it also tries to read sim's
/// surface at each check and counts the refusals.
class CancelAt : public Interrupter
{
public:
    explicit CancelAt(long n, const Simulation* sim = nullptr) : mN(n), mSim(sim) {}
    bool wasInterrupted(int percent = -1) override
    {
        if (mSim) {
            try {
                (void)mSim->surface();
            } catch (const Busy&) {
                ++mRefused;
            }
        }
        if (++mChecks >= mN) cancel();
        return Interrupter::wasInterrupted(percent);
    }
    long checks() const { return mChecks; }
    long refused() const { return mRefused; }

private:
    const long mN;
    const Simulation* mSim;
    std::atomic<long> mChecks{0}, mRefused{0};
};

/// A ball on the ground (draped layers on the ball, deposits of F_s on the ground) with a frame's worth
/// of snow on it.
Simulation ballOnGround()
{
    initializeOpenVdb();
    const double dx = 0.025, r = 0.05;
    ScanOptions o;
    o.voxelSize = dx;
    o.halfWidthVoxels = Simulation::requiredHalfWidth(r, dx);
    BuildupSettings s;
    s.radius = r;
    s.snowfall = 0.03;
    s.seed = 11;
    s.bufferSize = 16;  // several re-initializations a frame, so a cancel can come after one
    Simulation sim(scanConvert({test::box({-0.5f, -0.5f, -0.1f}, {0.5f, 0.5f, 0.0f}),
                                test::sphere(0.2, {0.0, 0.0, 0.2}, 24, 48)}, o), s);
    sim.runFrame();
    return sim;
}

} // namespace

TEST(LeafBackup, RestoresWrittenLeavesNewLeavesAndPrunedBranches)
{
    auto grid = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(2.0f, openvdb::Vec3f(0.0f), 0.05f, 3.0f);
    const auto before = grid->deepCopy();
    LeafBackup backup(grid->tree());
    auto acc = grid->getAccessor();
    const openvdb::Coord onSurface(40, 0, 0), farOutside(80, 80, 80), deepInside(0, 0, 0);
    ASSERT_TRUE(grid->tree().probeConstLeaf(onSurface));
    ASSERT_FALSE(grid->tree().probeConstLeaf(farOutside));
    ASSERT_FALSE(grid->tree().probeConstLeaf(deepInside));
    for (const openvdb::Coord& ijk : {onSurface, onSurface.offsetBy(1, 0, 0), farOutside, deepInside}) {
        backup.keep(ijk);
        acc.setValue(ijk, 0.01f);
    }
    EXPECT_EQ(backup.size(), 3u);  // two writes in one leaf
    // A whole leaf emptied and pruned away: restored, its branch made again.
    const openvdb::Coord pruned = onSurface.offsetBy(0, 8, 0);
    ASSERT_TRUE(grid->tree().probeConstLeaf(pruned));
    backup.keep(pruned);
    grid->tree().probeLeaf(pruned)->fill(grid->background(), false);
    openvdb::tools::pruneLevelSet(grid->tree());
    ASSERT_FALSE(grid->tree().probeConstLeaf(pruned));
    ASSERT_NE(firstDifference(*grid, *before), "");
    backup.restore();
    EXPECT_EQ(firstDifference(*grid, *before), "");
    EXPECT_EQ(backup.size(), 0u);
}

TEST(FrameBackup, ACancelAnywhereLeavesPhiDAsItWasAndTheFrameRunsAsIfNone)
{
    Simulation sim = ballOnGround(), reference = ballOnGround();
    reference.runFrame();
    const auto before = sim.surface()->deepCopy();  // sim.surface() not held: the frames run on it
    long whole = 0;  // checks in an uncanceled frame
    {
        Simulation counted = ballOnGround();
        CancelAt never(1L << 40);
        counted.runFrame(&never);
        whole = never.checks();
    }
    ASSERT_GT(whole, 20);
    int cancels = 0;
    for (long n = 1; n < whole; n = n * 2 + 1) {
        CancelAt at(n, &sim);
        EXPECT_THROW(sim.runFrame(&at), Cancelled) << "cancel at check " << n;
        EXPECT_GE(at.refused(), n - 1);  // so it ran on phi_D itself (the first check comes before)
        EXPECT_EQ(firstDifference(*sim.surface(), *before), "") << "cancel at check " << n << " of " << whole;
        EXPECT_EQ(sim.frame(), 1);
        ++cancels;
    }
    EXPECT_GE(cancels, 5);
    sim.runFrame();
    EXPECT_EQ(firstDifference(*sim.surface(), *reference.surface()), "");
}

TEST(FrameBackup, AHeldSurfaceIsNeverChangedAndIsRefusedWhileAFrameWritesIt)
{
    Simulation sim = ballOnGround();
    {
        const openvdb::FloatGrid::Ptr held = sim.surface();
        const auto copy = held->deepCopy();
        sim.runFrame();
        EXPECT_NE(sim.surface(), held);  // the frame ran on a copy
        EXPECT_EQ(firstDifference(*held, *copy), "");
    }
    // Not held: read at each check of the frame, every read is refused but the first (made before the
    // frame decides where it runs, and let go at once).
    CancelAt reader(1L << 40, &sim);
    sim.runFrame(&reader);
    EXPECT_GT(reader.refused(), 10);
    EXPECT_EQ(reader.refused(), reader.checks() - 1);
    EXPECT_NO_THROW(sim.surface());
}
