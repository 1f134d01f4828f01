#include "PackageTracer.h"

#include "snow/AngleOfRepose.h"
#include "snow/ShapeFunction.h"

#include <algorithm>
#include <cmath>

namespace snow::_internal {

namespace {

using openvdb::Vec3d;

constexpr double kGravity = 9.81;
constexpr int kMaxNudges = 32;
// After this many stable points in a row whose deposit test failed, smaller domains are tried too. A
// package in a pit about its own size (between a bunny's feet, in the dent of an earlier deposit) fails
// the full-size test at every point it can reach and used to slide there until it ran out of steps.
constexpr int kShrinkAfterFailures = 4;

/// A unit vector perpendicular to @a n.
Vec3d anyPerpendicular(const Vec3d& n)
{
    const Vec3d axis = std::abs(n.x()) < 0.9 ? Vec3d(1, 0, 0) : Vec3d(0, 1, 0);
    Vec3d e = axis - n * axis.dot(n);
    return e / e.length();
}

/// A random unit vector in the plane perpendicular to @a n.
Vec3d randomTangent(const Vec3d& n, Random& random)
{
    const Vec3d e1 = anyPerpendicular(n), e2 = n.cross(e1);
    const double a = 2.0 * M_PI * random.uniform();
    return e1 * std::cos(a) + e2 * std::sin(a);
}

/// Gravity (-Z) projected onto the tangent plane, normalized; random where the plane is flat.
Vec3d downhill(const Vec3d& n, Random& random)
{
    Vec3d t = Vec3d(0, 0, -1) + n * n.z();
    const double len = t.length();
    return len > 1e-3 ? t / len : randomTangent(n, random);
}

} // namespace

/// Air velocity at @a p: the solved wind field, or still air.
static inline Vec3d airAt(const TraceContext& c, const Vec3d& p) { return c.wind ? c.wind->velocity(p) : Vec3d(0.0); }

/// Wind package: first-order steps of the drag model dv/dt = g + (u(x) - v) / tau, tau = v_t / |g|
/// (drag taken implicitly, so a step longer than tau cannot overshoot), until |phi| <= r.
bool fallUntilContact(Package& p, Vec3d& velocity, const TraceContext& c, SurfaceProbe& probe, Random& random)
{
    const double r = p.radius();
    const double tau = c.settings->terminalSpeed / kGravity;
    // Steps stay under the package radius (and a wind cell) so it follows the air around obstacles.
    const double maxStep = c.wind ? std::min(r, c.wind->cellSize()) : 1e30;
    while (p.steps < c.settings->maxSteps) {
        ++p.steps;
        const double phi = probe.value(p.position);
        if (phi <= r) return true;
        // No surface lies within phi - r of the sphere: a step that long cannot pass through one.
        const double step = std::min(std::max(phi - r, 0.25 * c.voxelSize), maxStep);
        const double speed = std::max(velocity.length(), 1e-6);
        const double dt = step / speed;
        p.position += velocity * dt;
        Vec3d air = airAt(c, p.position);
        if (c.settings->flutter > 0.0) {  // seeded gusts on top of the mean wind
            air += Vec3d(random.uniform() - 0.5, random.uniform() - 0.5, random.uniform() - 0.5) *
                   (2.0 * c.settings->flutter);
        }
        velocity = (velocity + (Vec3d(0, 0, -kGravity) + air / tau) * dt) / (1.0 + dt / tau);
        if (!c.domain.contains(p.position)) return false;
    }
    return false;
}

/// Radius of the region a deposit at a site of angle @a theta may raise (see DepositDomain).
static double depositRadius(const Package& p, double theta, const TraceContext& c)
{
    const double r = p.radius();
    if (c.settings->depositDomain == DepositDomain::PackageSphere) return r;
    const double heightRatio = ShapeFunction::stableHeight(1.0, theta, c.angleOfRepose);  // h / r, <= 1
    if (heightRatio <= 0.0) return r;
    const double fit = std::cbrt(p.volume / (M_PI * heightRatio * ShapeFunction::volumeFactor(c.settings->alpha)));
    return std::clamp(fit, r, 2.0 * r);
}

bool findDepositSite(const Vec3d& xs, const Vec3d& n, double r, double dx, SurfaceProbe& probe,
                     Random& random, DepositSite& site)
{
    const Vec3d e1 = anyPerpendicular(n), e2 = n.cross(e1);
    const int samples = std::clamp(int(std::ceil(2.0 * M_PI * r / dx)), 12, 64);
    const double tolerance = 1e-3 * dx;
    Vec3d xi = xs;
    bool inside = false;
    for (int iteration = 0; iteration < 64 && !inside; ++iteration) {
        double dmax = -1e30;
        for (int k = 0; k < samples; ++k) {
            const double a = 2.0 * M_PI * k / samples;
            dmax = std::max(dmax, probe.value(xi + (e1 * std::cos(a) + e2 * std::sin(a)) * r));
        }
        if (dmax <= tolerance) inside = true;
        else xi -= n * dmax;
        if ((xs - xi).length() >= r) return false;  // the second test below would fail: stop early
    }
    if (!inside) return false;
    // The paper's second test reads |phi(x_i)| >= |x_s - x_i|, but for a distance field that holds with
    // equality on every flat surface; its stated purpose is that the domain still contains x_s.
    if (probe.value(xi) > tolerance || (xs - xi).length() >= r) return false;

    // The lowest point of the boundary circle, where the remainder goes. Where the circle's height
    // varies by less than a quarter voxel, below what the grid resolves, no point is lowest: a seeded
    // random one is taken. (Always going "downhill" there drains a level snowfield off its edges: each
    // remainder chain hops ~10 r along the faint slope a finite field always has.)
    Vec3d down = Vec3d(0, 0, -1) + n * n.z();  // steepest descent within the tangent plane
    const double tilt = down.length();         // sine of the tangent plane's slope
    down = r * tilt > 0.25 * dx ? down / tilt : randomTangent(n, random);
    site.surfacePoint = xs;
    site.centre = xi;
    site.normal = n;
    site.lowest = xi + down * r;
    return true;
}

TraceOutcome tracePackage(Package& p, const TraceContext& c, SurfaceProbe& probe)
{
    TraceOutcome outcome;
    Random random(p.id ^ 0xD1B54A32D192ED03ull);
    // Start at terminal speed, carried by the air where it starts.
    Vec3d velocity = airAt(c, p.position) + Vec3d(0, 0, -c.settings->terminalSpeed);
    const double r = p.radius();
    int failedTests = 0;  // consecutive stable points without room for a deposit
    while (p.steps < c.settings->maxSteps) {
        if (p.kind == PackageKind::Wind) {
            if (!fallUntilContact(p, velocity, c, probe, random)) {
                outcome.end = c.domain.contains(p.position) ? TraceOutcome::End::OutOfSteps
                                                            : TraceOutcome::End::LeftDomain;
                return outcome;
            }
            p.kind = PackageKind::Slide;
        }
        ++p.steps;
        Vec3d x = p.position, n;
        if (!probe.closestPoint(x, n)) {  // no usable gradient: let it fall on
            p.kind = PackageKind::Wind;
            p.position -= Vec3d(0, 0, c.voxelSize);
            continue;
        }
        if (n.z() < 0.0) {  // a downward-facing surface cannot hold it: nudge off, it falls again
            // In a gap narrower than the package it falls straight back onto the same face: stuck.
            if (outcome.reemitted >= kMaxNudges) break;
            p.position = x + n * (r + c.voxelSize);
            p.kind = PackageKind::Wind;
            velocity = airAt(c, p.position) + Vec3d(0, 0, -c.settings->terminalSpeed);
            ++outcome.reemitted;
            continue;
        }
        const double theta = surfaceAngle(n.z());
        if (isStable(theta, c.angleOfRepose)) {
            // A smaller domain where the full one finds no room (next to a sharp edge, where the boundary
            // circle never gets inside, or in a pit): a small deposit plus a remainder beats sliding off.
            // FitVolume shrinks at once, the paper's rule only for a package that keeps failing.
            const bool shrink = c.settings->depositDomain == DepositDomain::FitVolume ||
                                failedTests >= kShrinkAfterFailures;
            const double smallest = shrink ? 1.5 * c.voxelSize : r;
            for (double domain = depositRadius(p, theta, c); domain >= std::min(smallest, r); domain /= 1.5) {
                if (findDepositSite(x, n, domain, c.voxelSize, probe, random, outcome.site)) {
                    outcome.site.angle = theta;
                    outcome.site.radius = domain;
                    outcome.end = TraceOutcome::End::Deposit;
                    p.position = x;
                    return outcome;
                }
            }
            ++outcome.skipped;
            ++failedTests;
        } else {
            failedTests = 0;
        }
        // Unstable (or no room to deposit): slide one voxel along gravity in the tangent plane.
        p.position = x + downhill(n, random) * c.voxelSize;
        outcome.slid = true;
        if (!c.domain.contains(p.position)) {
            outcome.end = TraceOutcome::End::LeftDomain;
            return outcome;
        }
    }
    outcome.end = TraceOutcome::End::OutOfSteps;
    return outcome;
}

} // namespace snow::_internal
