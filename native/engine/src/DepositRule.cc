// DepositDomain's rules: the raise of phi_D a package makes where it comes to rest, and where the
// remainder of one that does not fit goes (the paper's section 4.5, with the departures in Hold).
#include "DepositRule.h"

#include "snow/ShapeFunction.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <vector>

namespace snow::_internal {

namespace {

using openvdb::Vec3d;

/// The shape of a deposit at @a site with a domain of radius @a radius.
DepositShape shapeAt(const DepositRun& run, const DepositSite& site, double radius)
{
    DepositShape shape;
    shape.centre = site.centre;
    shape.normal = site.normal;
    shape.profile.r = radius;
    shape.profile.alpha = run.settings.alpha;
    shape.profile.h = ShapeFunction::stableHeight(radius, site.angle, run.context.angleOfRepose);
    // Fill a voxel below the moved centre's tangent plane: everything between it and the surface point
    // is inside phi_D already. (Filling as deep again as the centre had moved in reached through thin
    // objects: a wide deposit on a 20 cm slab grew snow under it.) A deposit resting on the surface
    // fills down to its rim instead (findHoldSite).
    shape.floor = site.floor >= 0.0 ? site.floor : run.context.voxelSize;
    return shape;
}

/// measureDeposit(), widening @a reads by the voxels it reads.
double measured(const DepositRun& run, const DepositShape& shape, openvdb::CoordBBox& reads)
{
    reads.expand(measureReads(run.surface, shape));
    return measureDeposit(run.surface, shape);
}

/// planDeposit(), widening @a reads by the voxels it reads.
DepositPlan planned(const DepositRun& run, const DepositShape& shape, openvdb::CoordBBox& reads)
{
    reads.expand(planReads(run.surface, shape));
    return planDeposit(run.surface, shape);
}

/// A probe on phi_D that widens @a reads by every voxel it reads.
struct RecordingProbe : SurfaceProbe
{
    RecordingProbe(const DepositRun& run, openvdb::CoordBBox& reads) : SurfaceProbe(run.surface, run.context.coarse)
    {
        recordReads(&reads);
    }
};

/// A deposit's shape and the volume it would add to phi_D as it is now.
struct Trial
{
    DepositShape shape;
    DepositSite site;
    double volume = -1.0;  ///< < 0: no deposit site for this radius
};

/// DepositDomain::FitVolume: the largest domain, between the package radius and kMaxDomain times it,
/// whose raise adds no more than the package holds. The raise is measured (dry run), not predicted,
/// since on bumpy snow much of a shape lies inside snow already there.
Trial fitDomain(const DepositRun& run, const Package& p, const DepositSite& first, SurfaceProbe& probe,
                openvdb::CoordBBox& reads)
{
    constexpr double kMaxDomain = kFitMaxDomain, kGrowth = 1.3;
    constexpr int kBisections = 4;
    auto trial = [&](double radius) {
        Trial t;
        Random random(mixSeed(p.id, 0x5EEDull));
        if (!findDepositSite(first.surfacePoint, first.normal, radius, run.context.voxelSize, probe, random, t.site)) {
            return t;
        }
        t.site.angle = first.angle;
        t.site.radius = radius;
        t.shape = shapeAt(run, t.site, radius);
        t.volume = measured(run, t.shape, reads);
        return t;
    };
    const double rMax = kMaxDomain * p.radius();
    Trial lo = trial(std::min(p.radius(), first.radius));
    if (lo.volume < 0.0 || lo.volume >= p.volume || first.radius < p.radius()) return lo;
    Trial hi;
    for (double radius = std::max(first.radius, p.radius() * kGrowth);; radius = std::min(radius * kGrowth, rMax)) {
        hi = trial(radius);
        if (hi.volume < 0.0) return lo;  // no room for a wider domain here
        if (hi.volume >= p.volume) break;
        lo = hi;
        if (radius >= rMax) return lo;
    }
    for (int i = 0; i < kBisections; ++i) {
        Trial mid = trial(0.5 * (lo.site.radius + hi.site.radius));
        if (mid.volume < 0.0) break;
        (mid.volume < p.volume ? lo : hi) = mid;
    }
    return lo;
}

/// The largest x in [lo, hi] with f(x) <= target for an increasing f, by regula falsi (Illinois) from
/// the bracket's values @a flo <= target < @a fhi; stops once within @a tolerance below the target.
template<typename F>
double largestBelow(F&& f, double lo, double flo, double hi, double fhi, double target, double tolerance)
{
    double below = flo;  // f(lo) itself; flo and fhi are the (Illinois-weighted) ends of the secant
    int side = 0;
    for (int i = 0; i < 12 && target - below > tolerance; ++i) {
        const double x = std::clamp(fhi > flo ? lo + (hi - lo) * (target - flo) / (fhi - flo) : 0.5 * (lo + hi), lo, hi);
        const double fx = f(x);
        if (fx <= target) {
            lo = x, flo = below = fx;
            if (side == -1) fhi = target + 0.5 * (fhi - target);  // Illinois: keep the far end moving
            side = -1;
        } else {
            hi = x, fhi = fx;
            if (side == 1) flo = target - 0.5 * (target - flo);
            side = 1;
        }
    }
    return lo;
}

/// A deposit's shape and, when it was measured already (a dry run, measureDeposit), the volume it adds:
/// its plan's, to a rounding (the two scale the same sum by dx^3 in another order).
struct HeldShape
{
    DepositShape shape;
    double volume = -1.0;  ///< < 0: not measured
};

/// A wider Hold domain's site and what its stable shape holds (found: its rim goes inside phi_D).
struct Wider
{
    bool found = false;
    DepositSite site;
    double full = 0.0;  ///< m^3, at the stable height
    openvdb::CoordBBox reads;  ///< of phi_D, finding and measuring it
};

/// holdDeposit()'s wider domains from the tracer's @a first, 1.25 times wider each up to kHoldMaxDomain,
/// each with its site (findHoldSite) and, where found, @a fullAt(site), the volume its stable shape
/// holds (a dry run), in parallel: the search takes them narrowest first and stops at the first without a site
/// or holding more than the package, so a wider one is measured only while no narrower one is known to
/// stop it (and may be measured in vain, never read). @a fullAt(site, reads) widens reads by what it
/// reads; each Wider keeps its own. Each reads only phi_D and seeds its own stream,
/// so the search comes out as one by one. One by one, on the Figure 10 bunny (where nearly every
/// domain holds almost nothing, so all four are measured) they kept one thread busy while the other
/// waited.
template<typename FullAt>
std::vector<Wider> measureWider(const DepositRun& run, const Package& p, const DepositSite& first, FullAt&& fullAt)
{
    std::vector<double> radii;
    const double widest = kHoldMaxDomain * p.radius();
    if (first.radius >= kHoldDomain * p.radius() - 1e-12) {  // a domain the tracer had to shrink is not widened
        for (double radius = first.radius; radius < widest;) radii.push_back(radius = std::min(radius * 1.25, widest));
    }
    std::vector<Wider> wider(radii.size());
    std::atomic<std::size_t> stops{radii.size()};  // the narrowest known to stop the search
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, radii.size(), 1), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t k = r.begin(); k != r.end(); ++k) {
            if (k > stops.load(std::memory_order_relaxed)) continue;
            Wider& w = wider[k];
            RecordingProbe probe(run, w.reads);
            Random random(mixSeed(p.id, 0x5EEDull));
            w.found = findHoldSite(first.surfacePoint, first.normal, radii[k], run.context.voxelSize, probe, random, w.site);
            if (w.found) {
                w.site.angle = first.angle;
                w.full = fullAt(w.site, w.reads);
            }
            if (!w.found || w.full > p.volume) {
                std::size_t known = stops.load(std::memory_order_relaxed);
                while (k < known && !stops.compare_exchange_weak(known, k, std::memory_order_relaxed)) {
                }
            }
        }
    });
    return wider;
}

/// DepositDomain::Hold: the deposit at @a site that holds the package, measured on phi_D (dry runs): the
/// tracer's domain, else the first wider one (up to kHoldMaxDomain, its rim still inside phi_D) whose
/// stable shape holds more than the package, with its height fitted to hold exactly the package (a low
/// mound reads as a layer). What the widest stable shape cannot hold is the remainder. Widens @a reads
/// by the voxels of phi_D it reads.
HeldShape holdDeposit(const DepositRun& run, const Package& p, DepositSite& site, openvdb::CoordBBox& reads)
{
    const double target = p.volume, tolerance = run.minVolume;
    const DepositSite first = site;
    auto shapeFor = [&](const DepositSite& s, double height) {
        DepositShape shape = shapeAt(run, s, s.radius);
        shape.profile.h = height;
        return shape;
    };
    auto stableHeight = [&](double radius) {
        return ShapeFunction::stableHeight(radius, first.angle, run.context.angleOfRepose);
    };
    const double full0 = measured(run, shapeFor(first, stableHeight(first.radius)), reads);
    // Wider, at the stable height, while the rim still goes in, until one holds more than the package:
    // then its height is fitted. A domain the tracer had to shrink is not widened.
    auto fitHeight = [&](const DepositSite& s, double full) {
        const double hs = stableHeight(s.radius);
        return HeldShape{shapeFor(s, largestBelow([&](double x) { return measured(run, shapeFor(s, x), reads); },
                                                  0.0, 0.0, hs, full, target, tolerance))};
    };
    if (full0 > target) return fitHeight(first, full0);  // the tracer's domain holds it
    const std::vector<Wider> wider = measureWider(run, p, first, [&](const DepositSite& s, openvdb::CoordBBox& found) {
        return measured(run, shapeFor(s, stableHeight(s.radius)), found);
    });
    DepositSite fits = first;  // of the domains that hold less than the package, the one holding most
    double most = full0;
    for (const Wider& w : wider) {  // in order, narrowest first: the first that holds more than the package
        // What this search read: those measured in vain past its end change nothing it decides (and
        // whether they were measured at all depends on the threads' timing).
        reads.expand(w.reads);
        if (!w.found) break;
        if (w.full > target) {
            site = w.site;
            return fitHeight(w.site, w.full);
        }
        if (w.full > most) fits = w.site, most = w.full;
    }
    site = fits;  // the widest stable shape holds less than the package: the rest goes on
    return HeldShape{shapeFor(fits, stableHeight(fits.radius)), most};
}

/// How steeply (degrees, negative downhill) the way inwards from an edge, -@a edge, climbs on the object
/// at @a at, whose support is @a below; 90 where there is no object or no slope to read. An object's
/// slope alone overstates it: across a tilted plate, away from its side edges, the way is level however
/// steep the plate.
double inwardClimb(SurfaceProbe& solid, const Vec3d& at, const Support& below, const Vec3d& edge)
{
    if (!std::isfinite(below.slope)) return 90.0;
    Vec3d g;
    solid.valueAndGradient(at - Vec3d(0, 0, below.depth), g);
    const double len = g.length();
    if (len < 1e-9) return 90.0;
    const Vec3d m = g / len, along = -edge - m * m.dot(-edge);  // -edge in the object's tangent plane
    const double l = along.length();
    return l > 1e-6 ? std::asin(std::clamp(along.z() / l, -1.0, 1.0)) * 180.0 / M_PI : 90.0;
}

/// Where DepositDomain::Hold sends a remainder from @a site: away from an edge of the object beneath,
/// else downhill.
///
/// What a stable site cannot hold is, almost always, snow landed next to an edge: where the snow on a
/// plate rounds off into a shoulder there is no room for a deposit's rim, and the paper's "lowest
/// point" sends the rest over the edge. Of the packages a level 0.8 x 1.2 m plate lost (r = 3 cm, 6
/// frames), 98% were such remainders, and it kept 75% of its snow (68% at -15 C). So next to an edge of
/// the object (objectEdgeDirection) the rest goes inwards, away from it, where the object a domain
/// radius in is no steeper than kHoldInwardSlope and kHoldInwardMargin inside the limit: the plate
/// then keeps 98% (88%), a 35 degree one 90% instead of 71%. On a steeper object inwards is uphill on
/// a face with no more room: remainders climbed it dozens of times each, a 64.6 degree plate kept no
/// more and the Figure 9 cap's 1-voxel layer ended 5 degrees shorter. What limits that is the climb
/// of the way inwards (inwardClimb), not the object's slope: from a tilted plate's side edges the way
/// in is level. Judged by the slope, the side strips of steep plates sent their remainders down the
/// strip and over the low edge; they lost 13% of the layer where a ramp at the limit loses 4% (64.6
/// degrees at -5 C) / 8% (47.3 at -15 C). Going in there too, those plates keep 66.0% / 59.4% instead
/// of 61.9% / 56.6% (35 degrees: 92.9% / 71.4% instead of 90.5% / 70.5%). Elsewhere: down the tangent
/// plane where it slopes (by more than a quarter voxel across the domain), else towards the lowest part
/// of the surface round the domain's rim (a hollow), on ground level all round nowhere (zero): it
/// deposits again where it is. Never in a random direction. With @a inwards false (a chain whose
/// deposits held almost nothing more than kHoldInwardStalls times) never inwards: such a chain went back
/// and forth across a ridge for hundreds of hops.
openvdb::Vec3d holdHeading(const DepositRun& run, const DepositSite& site, bool inwards, SurfaceProbe& probe, Random& random)
{
    const Vec3d& n = site.normal;
    const double R = site.radius, dx = run.context.voxelSize;
    Vec3d down = Vec3d(0, 0, -1) + n * n.z();
    const double tilt = down.length();
    const bool tilted = R * tilt > 0.25 * dx;
    SurfaceProbe solid(*run.context.solid);
    const Vec3d edge = objectEdgeDirection(site.surfacePoint, R, dx, solid, random);
    if (inwards && edge.lengthSqr() > 0.0) {
        const Vec3d inwards = site.surfacePoint - edge * R;
        const Support below = supportBelow(inwards, 8.0 * R, dx, solid);
        const double steepest = std::min(kHoldInwardSlope, 90.0 - run.context.angleOfRepose - kHoldInwardMargin);
        if (below.slope <= steepest || inwardClimb(solid, inwards, below, edge) <= steepest) return -edge;
    }
    if (tilted) return down / tilt;
    return dropDirection(site.surfacePoint, n, R, dx, probe, random);
}

/// DepositDomain::Hold where the stable shape over the tangent plane holds (almost) none of package @a p
/// (isStall: @a held): the layer draped over phi_D at the site instead (DrapedLayer), kHoldDomain to
/// kHoldMaxDomain package radii wide, its height fitted to hold the package. Where it holds more than
/// @a held, returns true with its plan in @a plan and the site's centre and radius moved to it. Widens
/// @a reads by the voxels of phi_D the layer reads.
bool drapeLayer(const DepositRun& run, const Package& p, DepositSite& site, double held, DepositPlan& plan,
                openvdb::CoordBBox& reads)
{
    const double target = p.volume, alpha = run.settings.alpha, widest = kHoldMaxDomain * p.radius();
    const DrapedLayer layer(run.surface, *run.context.solid, site.surfacePoint, widest, run.context.angleOfRepose,
                            kHoldDrapeVoxels * run.context.voxelSize);
    reads.expand(layer.reads());
    const double top = layer.maxHeight();
    if (top <= 0.0) return false;
    std::vector<double> radii;  // narrowest first
    for (double r = kHoldDomain * p.radius();; r = std::min(r * 1.25, widest)) {
        radii.push_back(r);
        if (r >= widest) break;
    }
    // The narrowest domain whose full-height layer holds more than the package, its height fitted; else
    // the narrowest holding the most. A layer holds no less in a wider domain (each voxel's lowering
    // grows with the radius, and more voxels take part), so when the widest holds no more than the
    // package, the narrowest holding the most is found from the wide end: two measures, not five
    // (nearly every layer on the Figure 10 bunny is such a one), the same domain.
    const double widestFull = layer.measure(radii.back(), alpha, top);
    double radius = 0.0, height = 0.0;
    if (widestFull <= target) {
        if (!(widestFull > held)) return false;
        std::size_t k = radii.size() - 1;
        while (k > 0 && !(layer.measure(radii[k - 1], alpha, top) < widestFull)) --k;
        radius = radii[k], height = top;
    } else {
        double most = held;
        for (const double r : radii) {
            const double full = r == radii.back() ? widestFull : layer.measure(r, alpha, top);
            if (full > target) {
                radius = r;
                height = largestBelow([&](double h) { return layer.measure(r, alpha, h); }, 0.0, 0.0, top, full, target,
                                      run.minVolume);
                break;
            }
            if (full > most) most = full, radius = r, height = top;
        }
    }
    if (radius <= 0.0) return false;
    plan = layer.plan(radius, alpha, height);
    plan.layer = true;
    site.centre = site.surfacePoint;
    site.radius = radius;
    return true;
}

} // namespace

bool isStall(double added, const Package& p) { return added < kHoldStallShare * p.volume; }

/// The raise of phi_D for package @a p at the stable site its trace found (the site FitVolume settles
/// on replaces @a site). Reads only.
DepositPlan planPackage(const DepositRun& run, const Package& p, DepositSite& site, openvdb::CoordBBox& reads)
{
    if (run.settings.depositDomain == DepositDomain::Hold) {
        // A stall's own plan is made only when no layer replaces it: its volume was measured already (by
        // the dry run, which agrees with the plan's to a rounding: a decision could differ only at a
        // tie). On the Figure 10 bunny, where every deposit stalls, such a plan cost 0.6 ms, thrown away.
        const HeldShape held = holdDeposit(run, p, site, reads);
        DepositPlan plan;
        if (held.volume < 0.0) plan = planned(run, held.shape, reads);
        const double added = held.volume < 0.0 ? plan.added : held.volume;
        const bool draped = isStall(added, p) && drapeLayer(run, p, site, added, plan, reads);
        if (!draped && held.volume >= 0.0) plan = planned(run, held.shape, reads);
        RecordingProbe probe(run, reads);
        Random random(mixSeed(p.id, 0xD20Bull));
        const bool inwards = p.stalls + (isStall(plan.added, p) ? 1 : 0) <= kHoldInwardStalls;
        site.lowest = site.centre + holdHeading(run, site, inwards, probe, random) * site.radius;
        return plan;
    }
    DepositShape shape = shapeAt(run, site, site.radius);
    if (run.settings.depositDomain == DepositDomain::FitVolume) {
        RecordingProbe probe(run, reads);  // phi_D with this batch's earlier deposits
        const Trial fit = fitDomain(run, p, site, probe, reads);
        if (fit.volume >= 0.0) {
            site = fit.site;
            shape = fit.shape;
        }
    }
    return planned(run, shape, reads);
}

} // namespace snow::_internal
