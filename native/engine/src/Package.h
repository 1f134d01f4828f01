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

/// A sphere of snow of a given volume; its radius follows from the volume.
struct Package
{
    openvdb::Vec3d position;
    double volume = 0.0;
    PackageKind kind = PackageKind::Wind;
    std::uint64_t id = 0;  ///< seeds the package's random stream
    int steps = 0;         ///< steps taken, carried over to its remainders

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
};

/// How a trace ended, and what happened on the way.
struct TraceOutcome
{
    enum class End { Deposit, LeftDomain, OutOfSteps } end = End::OutOfSteps;
    DepositSite site;
    int reemitted = 0;
    int skipped = 0;
    bool slid = false;
};

} // namespace snow::_internal
