#include "PackageTracer.h"

#include "snow/AngleOfRepose.h"
#include "snow/ShapeFunction.h"

#include <algorithm>
#include <cmath>
#include <optional>

namespace snow::_internal {

namespace {

using openvdb::Vec3d;

constexpr double kGravity = 9.81;
constexpr int kMaxNudges = 32;
// At most this many times a package is carried off a steep face by the wind (entrainedBy); then it
// slides down the face as in still air, so a package pinned in an eddy cannot loop.
constexpr int kMaxEntrainments = 8;
// After this many stable points in a row whose deposit test failed, smaller domains are tried too. A
// package in a pit about its own size (between a bunny's feet, in the dent of an earlier deposit) fails
// the full-size test at every point it can reach and used to slide there until it ran out of steps.
constexpr int kShrinkAfterFailures = 4;

/// DepositDomain::Hold: a slide whose step comes back within this many voxels of where it started makes
/// no headway: the package is pinned there.
constexpr double kPinnedSlide = 0.25;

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

/// The slide direction on a surface of normal @a n: down the slope; on level ground, on along
/// @a heading (the way it went last, updated), or a random way where it has none. A fresh random way at
/// every level step is a random walk: a package shed on a wide level face it may not stick to (a block
/// role's roof) took (half-width / voxel)^2 steps to leave it, and ran out of them on a 10 m roof.
Vec3d downhill(const Vec3d& n, Vec3d& heading, Random& random)
{
    Vec3d t = Vec3d(0, 0, -1) + n * n.z();
    const double len = t.length();
    if (len > 1e-3) return t / len;
    Vec3d on = heading - n * heading.dot(n);
    heading = on.length() > 0.5 ? on.unit() : randomTangent(n, random);
    return heading;
}

} // namespace

/// Air velocity at @a p: the solved wind field, or still air.
static inline Vec3d airAt(const TraceContext& c, const Vec3d& p) { return c.wind ? c.wind->velocity(p) : Vec3d(0.0); }

/// Wind package: first-order steps of the drag model dv/dt = g + (u(x) - v) / tau, tau = v_t / |g|
/// (drag taken implicitly, so a step longer than tau cannot overshoot), until |phi| <= r.
bool fallUntilContact(Package& p, Vec3d& velocity, const TraceContext& c, SurfaceProbe& probe, Random& random,
                      PathAudit* audit)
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
        const double step = std::min({std::max(phi - r, 0.25 * c.voxelSize), maxStep, probe.maxStep(phi)});
        const double speed = std::max(velocity.length(), 1e-6);
        const double dt = step / speed;
        const Vec3d from = p.position;
        p.position += velocity * dt;
        if (audit) (*audit)(from, p.position);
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
    if (c.settings->depositDomain == DepositDomain::Hold) return kHoldDomain * r;
    const double heightRatio = ShapeFunction::stableHeight(1.0, theta, c.angleOfRepose);  // h / r, <= 1
    if (heightRatio <= 0.0) return r;
    const double fit = std::cbrt(p.volume / (M_PI * heightRatio * ShapeFunction::volumeFactor(c.settings->alpha)));
    return std::clamp(fit, r, 2.0 * r);
}

Vec3d dropDirection(const Vec3d& x, const Vec3d& axis, double radius, double dx, SurfaceProbe& probe,
                    Random& random)
{
    const Vec3d e1 = anyPerpendicular(axis), e2 = axis.cross(e1);
    const double start = 2.0 * M_PI * random.uniform();
    double highest = 0.25 * dx;
    Vec3d heading(0.0);
    for (int k = 0; k < 32; ++k) {
        const double a = start + 2.0 * M_PI * k / 32;
        const Vec3d u = e1 * std::cos(a) + e2 * std::sin(a);
        const double phi = probe.value(x + u * radius);
        if (phi > highest) highest = phi, heading = u;
    }
    return heading;
}

Support supportBelow(Vec3d x, double reach, double dx, SurfaceProbe& solid)
{
    for (double down = 0.0; down <= reach;) {
        Vec3d g;
        const double phi = solid.valueAndGradient(x, g);
        if (phi < dx) {
            Support s;
            s.depth = down + std::max(phi, 0.0);
            const double len = g.length();
            if (len > 0.5) s.slope = 90.0 - surfaceAngle(g.z() / len);
            return s;
        }
        const double step = std::max(phi, 0.5 * dx);
        x.z() -= step;
        down += step;
    }
    return Support();
}

Vec3d objectEdgeDirection(const Vec3d& x, double radius, double dx, SurfaceProbe& solid, Random& random)
{
    const double here = supportBelow(x, 8.0 * radius, dx, solid).depth;
    if (!std::isfinite(here)) return Vec3d(0.0);
    // The mean of the open directions, not the first one found: they form an arc about the edge's
    // outward normal, and a scan from a random start mostly enters the arc at one end, off that normal
    // by up to the arc's half width (90 degrees right at the edge). Along a tilted plate's side edge
    // such a heading runs partly up or down the slope instead of level across it (see holdHeading).
    const double start = 2.0 * M_PI * random.uniform();
    Vec3d first(0.0), sum(0.0);
    for (int k = 0; k < 16; ++k) {
        const double a = start + 2.0 * M_PI * k / 16;
        const Vec3d u(std::cos(a), std::sin(a), 0.0);
        if (!std::isfinite(supportBelow(x + u * radius, here + 2.0 * radius, dx, solid).depth)) {
            if (first.lengthSqr() == 0.0) first = u;
            sum += u;
        }
    }
    // Open all round but for a narrow ridge (a thin wall's top): no mean to speak of; the first found.
    return sum.length() > 0.25 ? sum / sum.length() : first;
}

bool findHoldSite(const Vec3d& xs, const Vec3d& n, double r, double dx, SurfaceProbe& probe, Random& random,
                  DepositSite& site)
{
    if (!findDepositSite(xs, n, r, dx, probe, random, site)) return false;
    site.radius = r;
    const double moved = (site.centre - xs).length();
    if (moved <= kHoldRest * dx) {
        site.lowest += xs - site.centre;  // the same heading from the resting centre
        site.centre = xs;
        site.floor = moved + kHoldFloor * dx;
    }
    return true;
}

bool findDepositSite(const Vec3d& xs, const Vec3d& n, double r, double dx, SurfaceProbe& probe,
                     Random& random, DepositSite& site)
{
    const Vec3d e1 = anyPerpendicular(n), e2 = n.cross(e1);
    const int samples = std::clamp(int(std::ceil(2.0 * M_PI * r / dx)), 12, 64);
    const double tolerance = 1e-3 * dx;
    // The boundary circle about its centre, once: the inward moves only shift it (its sines and cosines,
    // taken again in every move, were a quarter of Hold's search for wider domains on the slab scene).
    Vec3d ring[64];
    for (int k = 0; k < samples; ++k) {
        const double a = 2.0 * M_PI * k / samples;
        ring[k] = (e1 * std::cos(a) + e2 * std::sin(a)) * r;
    }
    Vec3d xi = xs;
    bool inside = false;
    for (int iteration = 0; iteration < 64 && !inside; ++iteration) {
        double dmax = -1e30;
        for (int k = 0; k < samples; ++k) dmax = std::max(dmax, probe.value(xi + ring[k]));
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

namespace {

/// The rule's deposit site at the stable surface point @a x (normal @a n, angle @a theta), or false
/// when there is no room for one.
bool chooseDepositSite(const Package& p, const Vec3d& x, const Vec3d& n, const Vec3d& axis, double theta,
                       int failedTests, const TraceContext& c, SurfaceProbe& probe, Random& random,
                       PathAudit& audit, DepositSite& site)
{
    if (c.settings->depositDomain == DepositDomain::Hold) {
        // The paper's inward move, so the deposit's rim lies inside phi_D and the raise cannot hang over
        // anything. Where the full domain's rim will not go in (next to an edge), the site first moves
        // away from the drop, up to one domain radius along the surface, before the domain shrinks: a
        // package landing at a table's edge stays on the table. Its height and size are fitted to the
        // package when it is planned (DepositRule.cc).
        const double radius = kHoldDomain * p.radius();
        Vec3d at = x, normal = n, away(0.0);
        for (double walked = 0.0;; walked += c.voxelSize) {
            if (findHoldSite(at, axis, radius, c.voxelSize, probe, random, site)) {
                site.angle = theta;
                return true;
            }
            const Vec3d drop = dropDirection(at, axis, radius, c.voxelSize, probe, random);
            if (drop.lengthSqr() > 0.0) away = -drop;  // once the drop fades, on the same way
            if (walked >= radius + c.voxelSize || away.lengthSqr() == 0.0 ||
                walkOnSurface(probe, at, normal, away, c.voxelSize, c.voxelSize, audit) < 0.5 * c.voxelSize) {
                break;
            }
        }
    }
    // A smaller domain where the full one finds no room (next to a sharp edge, where the boundary
    // circle never gets inside, or in a pit): a small deposit plus a remainder beats sliding off.
    // Hold and FitVolume shrink at once, the paper's rule only for a package that keeps failing.
    const double r = p.radius();
    const bool hold = c.settings->depositDomain == DepositDomain::Hold;
    const bool shrink = c.settings->depositDomain != DepositDomain::PackageSphere || failedTests >= kShrinkAfterFailures;
    const double smallest = shrink ? 1.5 * c.voxelSize : r;
    const double widest = hold ? depositRadius(p, theta, c) / 1.5 : depositRadius(p, theta, c);  // Hold tried it
    for (double domain = widest; domain >= std::min(smallest, r); domain /= 1.5) {
        const bool found = hold ? findHoldSite(x, axis, domain, c.voxelSize, probe, random, site)
                                : findDepositSite(x, n, domain, c.voxelSize, probe, random, site);
        if (found) {
            site.angle = theta;
            site.radius = domain;
            return true;
        }
    }
    return false;
}

/// DepositDomain::Hold: a site resting on the surface at @a x (as findHoldSite's where the centre barely
/// moves in), oriented by @a axis, for a domain of @a radius; the rule sets where its remainder goes.
DepositSite restingSite(const Vec3d& x, const Vec3d& axis, double theta, double radius, double dx)
{
    DepositSite site;
    site.surfacePoint = x;
    site.centre = x;
    site.normal = axis;
    site.lowest = x;
    site.angle = theta;
    site.radius = radius;
    site.floor = kHoldFloor * dx;
    return site;
}

/// Whether the wind carries a package at surface point @a x (normal @a n, slope @a theta degrees) off
/// the face, and to where (@a carried: a package radius and a voxel out, through free space).
///
/// On a face at slope theta, gravity pulls a resting package down it with g sin(theta); the air drags
/// it with (u - v) / tau, tau = v_t / g, so from rest the air along the face, u_t, wins where
/// |u_t| > v_t sin(theta). Without this a package touching a table's leg in a 4 m/s wind slid down the
/// leg, whose face does not feel the wind, and grew a drift at its foot (the table's legs caught snow
/// from their whole height); a face the snow could rest on (stable) is never left this way. A departure
/// from the paper, whose slide packages ignore the wind: DepositDomain::Hold only, as its other ones.
bool entrainedBy(const TraceContext& c, SurfaceProbe& probe, const Vec3d& x, const Vec3d& n, double theta,
                 double r, Vec3d& carried)
{
    if (!c.wind || c.settings->depositDomain != DepositDomain::Hold) return false;
    const Vec3d beside = x + n * r;
    if (probe.value(beside) < 0.0) return false;
    const Vec3d air = airAt(c, beside);
    const Vec3d along = air - n * air.dot(n);
    if (along.length() <= c.settings->terminalSpeed * std::sin(theta * M_PI / 180.0)) return false;
    const double away = freeDistance(probe, x, n, r + c.voxelSize, c.voxelSize);
    if (away < 0.5 * c.voxelSize) return false;
    carried = x + n * away;
    return true;
}

} // namespace

TraceOutcome tracePackage(Package& p, const TraceContext& c, SurfaceProbe& probe)
{
    TraceOutcome outcome;
    PathAudit audit(c.solid, c.voxelSize);
    std::optional<SurfaceProbe> solid;
    if (c.solid) solid.emplace(*c.solid);
    Random random(p.id ^ 0xD1B54A32D192ED03ull);
    const double dx = c.voxelSize;
    // Start at terminal speed, carried by the air where it starts.
    Vec3d velocity = airAt(c, p.position) + Vec3d(0, 0, -c.settings->terminalSpeed);
    const double r = p.radius();
    int failedTests = 0;  // consecutive stable points without room for a deposit
    int entrained = 0;    // times the wind carried it off a steep face
    Vec3d heading(0.0);   // where it last slid on level ground (downhill)
    struct { Vec3d from{0.0}; int step = -2; } lastSlide;  // the last slide along the surface: whence, at which step
    auto finish = [&](TraceOutcome::End end) {
        outcome.end = end;
        outcome.crossings = audit.crossings();
        return outcome;
    };
    auto blocked = [&]() { return finish(TraceOutcome::End::Blocked); };
    while (p.steps < c.settings->maxSteps) {
        if (p.kind == PackageKind::Wind) {
            if (!fallUntilContact(p, velocity, c, probe, random, &audit)) {
                return finish(c.domain.contains(p.position) ? TraceOutcome::End::OutOfSteps
                                                            : TraceOutcome::End::LeftDomain);
            }
            p.kind = PackageKind::Slide;
        }
        ++p.steps;
        Vec3d x = p.position, n;
        if (!probe.closestPoint(x, n)) {
            // No gradient: beyond the narrow band. In the air it falls on; inside an object there is no
            // surface near to go to, and marching through it is what put snow under roofs.
            if (probe.value(p.position) < 0.0) return blocked();
            p.kind = PackageKind::Wind;
            continue;
        }
        // The nearest surface must not lie behind a solid. A package buried by a later deposit of its
        // batch (a remainder's start) digs out through that fresh snow: only the objects count then.
        const bool buried = probe.value(p.position) < -kFreePathDepth * dx;
        if (!segmentIsFree(buried && solid ? *solid : probe, p.position, x, dx)) return blocked();
        audit(p.position, x);
        p.position = x;
        if (n.z() < 0.0) {  // a downward-facing surface cannot hold it: nudge off, it falls again
            // In a gap narrower than the package it falls straight back onto the same face: stuck.
            if (outcome.reemitted >= kMaxNudges) break;
            const double away = freeDistance(probe, x, n, r + dx, dx);
            if (away < 0.5 * dx) return blocked();
            p.position = x + n * away;
            audit(x, p.position);
            p.kind = PackageKind::Wind;
            velocity = airAt(c, p.position) + Vec3d(0, 0, -c.settings->terminalSpeed);
            ++outcome.reemitted;
            continue;
        }
        // The paper judges stability at the surface point. The default rule also judges it, and
        // orients the deposit, at the deposit's own scale (the plane through the surface round its
        // domain, SurfaceProbe::meanNormal), so a bump of earlier snow does not tilt a deposit on level
        // ground, and a small ledge on a steep face holds nothing.
        const bool hold = c.settings->depositDomain == DepositDomain::Hold;
        const Vec3d axis = hold ? probe.meanNormal(x, n, kHoldDomain * r) : n;
        const double theta = hold ? std::min(surfaceAngle(axis.z()), surfaceAngle(n.z())) : surfaceAngle(n.z());
        const bool holds = isStable(theta, c.angleOfRepose) && landingSticks(c, x);
        if (holds) {
            if (chooseDepositSite(p, x, n, axis, theta, failedTests, c, probe, random, audit, outcome.site)) {
                return finish(TraceOutcome::End::Deposit);
            }
            ++outcome.skipped;
            ++failedTests;
        } else {
            failedTests = 0;
        }
        // A face that cannot hold snow (too steep, or one it may not stick to) does not hold it against
        // the wind either: where the air along the face pulls harder than gravity does, the package is
        // carried off with it.
        if (!holds && entrained < kMaxEntrainments) {
            Vec3d carried;
            if (entrainedBy(c, probe, x, n, theta, r, carried)) {
                ++entrained;
                ++outcome.entrained;
                audit(x, carried);
                p.position = carried;
                velocity = airAt(c, carried);
                velocity -= n * std::min(velocity.dot(n), 0.0);  // never into the face it leaves
                p.kind = PackageKind::Wind;
                continue;
            }
        }
        // Unstable (or no room to deposit): slide one voxel along gravity in the tangent plane, staying
        // on the surface; off an edge, into the air beside it (it falls from there).
        const Vec3d step = downhill(n, heading, random) * dx;
        Vec3d on = x, normal = n;
        if (stepOnSurface(probe, on, normal, step, dx)) {
            const bool back = (on - x).length() < kPinnedSlide * dx ||
                              (lastSlide.step == p.steps - 1 && (on - lastSlide.from).length() < kPinnedSlide * dx);
            if (hold && holds && back) {
                // Pinned: the step downhill comes back where it or the slide before it started (a crease
                // where the surface turns up ahead, on a rim too thin for any domain), and it would slide
                // on the spot until it ran out of steps, lost: on the Figure 10 bunny's ear and the Figure
                // 11 armadillo packages did 2,500-5,000 such steps in five of the 50 frames, up to 40% of
                // such a frame's time. It rests there instead, as a stable site with no room for a
                // tangent-plane deposit: the rule drapes it over the surface (DepositRule.cc). A chain
                // whose deposits held almost nothing kHoldInwardStalls times already would only rest
                // there again and again, a layer each time: it is stuck, and ends at once.
                if (p.stalls >= kHoldInwardStalls) break;
                outcome.site = restingSite(x, axis, theta, kHoldDomain * r, dx);
                return finish(TraceOutcome::End::Deposit);
            }
            lastSlide = {x, p.steps};
            p.position = on;
        } else if (probe.value(x + step) >= 0.0 && segmentIsFree(probe, x, x + step, dx)) {
            p.position = x + step;
        } else {
            return blocked();
        }
        audit(x, p.position);
        outcome.slid = true;
        if (!c.domain.contains(p.position)) return finish(TraceOutcome::End::LeftDomain);
    }
    return finish(TraceOutcome::End::OutOfSteps);
}

} // namespace snow::_internal
