// Internal: snow packages, the events a trace ends in, and the per-package random stream.
#pragma once

#include <openvdb/Types.h>

#include <cmath>
#include <cstdint>

namespace snow::_internal {

/// SplitMix64: tiny, fast, and seeded per package, so results never depend on which thread traced it.
class Random
{
public:
    explicit Random(std::uint64_t seed) : mState(seed) {}
    std::uint64_t next()
    {
        std::uint64_t z = (mState += 0x9E3779B97F4A7C15ull);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        return z ^ (z >> 31);
    }
    /// Uniform in [0, 1).
    double uniform() { return double(next() >> 11) * (1.0 / 9007199254740992.0); }

private:
    std::uint64_t mState;
};

inline std::uint64_t mixSeed(std::uint64_t a, std::uint64_t b)
{
    Random r(a * 0x2545F4914F6CDD1Dull ^ (b + 0x632BE59BD9B4E019ull));
    return r.next();
}

enum class PackageKind { Wind, Slide };

/// DepositDomain::Hold: a deposit's domain starts at kHoldDomain package radii (a mound 1.15 r high on
/// level ground) and grows up to kHoldMaxDomain to hold the whole package: on a fresh plane 4 r holds it
/// on any slope 4 degrees or more inside the limit, 3 r only 10 degrees or more (V_s = pi h R^2 C_alpha
/// with h = R tan(theta - theta_AOR)).
constexpr double kHoldDomain = 2.0;
constexpr double kHoldMaxDomain = 4.0;
/// DepositDomain::Hold: a deposit whose centre would move in by at most this (voxels) rests on the
/// surface instead, its floor reaching this much further below its rim's lowest point. Measured on the
/// Figure 9 spheres at -2 / -8 C, where the cap's 1-voxel layer ends and the unstable share of the snow
/// surface at -8 C: never resting 68 / 50 deg, 0.000; resting below 0.5 voxel 74 / 58 deg, 0.040; below
/// 1 voxel 79 / 62 deg, 0.127 (the rim of a deposit on a curved surface leaves a step that high).
constexpr double kHoldRest = 0.5;
/// DepositDomain::Hold: how far (voxels) a resting deposit's floor reaches below its rim's lowest point.
constexpr double kHoldFloor = 0.25;

/// DepositDomain::Hold: a remainder next to an object's edge goes inwards, away from it, only where
/// the object there is at most kHoldInwardSlope degrees steep and kHoldInwardMargin degrees inside the
/// limit slope, or the way inwards climbs it no more steeply than that (across a tilted plate from its
/// side edges: level); elsewhere it goes downhill (see holdHeading in DepositRule.cc). On steeper objects
/// going inwards is climbing: on a 64.6 degree plate at -5 C remainders climbed dozens of times each
/// and kept no more snow; on the Figure 9 sphere at -2 C (limit 83.9) they climbed its flanks and the
/// cap's 1-voxel layer ended at 70 degrees instead of 75.
constexpr double kHoldInwardSlope = 45.0;
constexpr double kHoldInwardMargin = 15.0;
/// DepositDomain::Hold: a deposit holding less than kHoldStallShare of its package stalls its chain;
/// after kHoldInwardStalls stalls a chain's remainders go downhill only, never inwards again.
constexpr double kHoldStallShare = 0.01;
constexpr int kHoldInwardStalls = 2;
/// DepositDomain::Hold: the highest draped layer (voxels) where the shape over the tangent plane stalls.
constexpr double kHoldDrapeVoxels = 4.0;

/// Packages one frame may emit: 10 million take about 0.6 GB with their trace state. A scene whose patch
/// needs more (objects kilometres apart, a tiny radius) is refused before the allocation, not swapped.
constexpr std::int64_t kMaxPackagesPerFrame = 10'000'000;

/// A sphere of snow of a given volume; its radius follows from the volume.
struct Package
{
    openvdb::Vec3d position;
    double volume = 0.0;
    PackageKind kind = PackageKind::Wind;
    std::uint64_t id = 0;  ///< seeds the package's random stream
    int steps = 0;         ///< steps taken, carried over to its remainders
    int stalls = 0;        ///< deposits of its chain that held (almost) none of it (DepositDomain::Hold)
    bool draped = false;   ///< the remainder of a draped layer: its deposit is expected to be one too

    double radius() const { return std::cbrt(volume * 3.0 / (4.0 * M_PI)); }
};

/// A stable point found by a trace, with the inward-moved centre x_i of section 4.4.
struct DepositSite
{
    openvdb::Vec3d surfacePoint;  ///< x_s
    openvdb::Vec3d centre;        ///< x_i
    openvdb::Vec3d normal;        ///< n at x_s
    openvdb::Vec3d lowest;        ///< lowest point of the domain's boundary circle, for the remainder
    double angle = 0.0;           ///< theta at x_s, degrees
    double radius = 0.0;          ///< radius of the deposit's domain (see DepositDomain)
    double floor = -1.0;          ///< depth of the shape's floor under its base; < 0: a voxel
};

/// How a trace ended, and what happened on the way.
struct TraceOutcome
{
    /// Blocked: every way on would pass through a solid (a gap narrower than the package, a point
    /// inside an object with no surface near); the package is counted as lost rather than put through.
    enum class End { Deposit, LeftDomain, OutOfSteps, Blocked } end = End::OutOfSteps;
    DepositSite site;
    int reemitted = 0;
    int entrained = 0;  ///< times the wind carried it off a face too steep to hold it
    int skipped = 0;
    int crossings = 0;  ///< moves whose path crossed phi_S (the audit of the free-path invariant; 0)
    bool slid = false;
};

} // namespace snow::_internal
