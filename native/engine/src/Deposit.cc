#include "Deposit.h"

#include "snow/AngleOfRepose.h"

#include <openvdb/tools/LevelSetTracker.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <queue>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <vector>

namespace snow::_internal {

namespace {

/// Fraction of a voxel inside the surface, for a distance @a phi at its centre.
inline double insideFraction(double phi, double dx) { return std::clamp(0.5 - phi / dx, 0.0, 1.0); }

/// Approximate signed distance to the deposit solid: below the graph of F_s, inside the sphere, above
/// the floor; @a sphere is the sphere's own term, |w| - r, which the caller has already.
inline double shapeDistance(const openvdb::Vec3d& w, double sphere, const DepositShape& s)
{
    const ShapeFunction& f = s.profile;
    const double z = w.dot(s.normal);
    const double d = (w - s.normal * z).length();
    const double slope = f.slope(d);
    const double graph = (z - f(d)) / std::sqrt(1.0 + slope * slope);  // first-order distance to a graph
    const double floor = -z - s.floor;
    return std::max({graph, sphere, floor});
}

/// Visit every voxel whose value the union with @a shape lowers: body(ijk, old, new).
template<typename AccessorT, typename Body>
void forEachRaisedVoxel(AccessorT& acc, double dx, float band, const DepositShape& shape, Body&& body)
{
    const double reach = shape.profile.r + band;  // the new surface lies within r; its band within r + band
    const openvdb::Vec3d c = shape.centre;
    const openvdb::Coord lo = openvdb::Coord::floor((c - openvdb::Vec3d(reach)) / dx);
    const openvdb::Coord hi = openvdb::Coord::floor((c + openvdb::Vec3d(reach)) / dx) + openvdb::Coord(1);
    openvdb::Coord ijk;
    for (ijk[0] = lo[0]; ijk[0] <= hi[0]; ++ijk[0]) {
        for (ijk[1] = lo[1]; ijk[1] <= hi[1]; ++ijk[1]) {
            for (ijk[2] = lo[2]; ijk[2] <= hi[2]; ++ijk[2]) {
                const openvdb::Vec3d w = ijk.asVec3d() * dx - c;
                const double d2 = w.lengthSqr();
                if (d2 > reach * reach) continue;
                const float old = acc.getValue(ijk);
                // The shape's distance is at least the sphere's: most voxels are rejected on that alone.
                const double sphere = std::sqrt(d2) - shape.profile.r;
                if (sphere >= double(old)) continue;
                const double phi = shapeDistance(w, sphere, shape);
                if (phi >= double(old)) continue;
                body(ijk, old, float(std::max(phi, -double(band))));
            }
        }
    }
}

/// The first-order fast-marching update: the u solving sum over the axes of max(u - a_k, 0)^2 = dx^2
/// for the smaller neighbour values a_k along each axis.
inline double eikonalUpdate(double a[3], double dx)
{
    std::sort(a, a + 3);
    double u = a[0] + dx;
    if (u <= a[1]) return u;
    u = 0.5 * (a[0] + a[1] + std::sqrt(std::max(2.0 * dx * dx - (a[0] - a[1]) * (a[0] - a[1]), 0.0)));
    if (u <= a[2]) return u;
    const double sum = a[0] + a[1] + a[2], squares = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
    return (sum + std::sqrt(std::max(sum * sum - 3.0 * (squares - dx * dx), 0.0))) / 3.0;
}

/// A voxel and its value, smallest value first (ties by coordinate, so the order never depends on
/// anything but the grid): the frontier of the layer's Dijkstra and fast-marching passes.
struct LaterEntry
{
    bool operator()(const std::pair<float, openvdb::Coord>& a, const std::pair<float, openvdb::Coord>& b) const
    {
        return a.first > b.first || (a.first == b.first && b.second < a.second);
    }
};
using NearestFirst = std::priority_queue<std::pair<float, openvdb::Coord>, std::vector<std::pair<float, openvdb::Coord>>, LaterEntry>;

} // namespace

double measureDeposit(const openvdb::FloatGrid& surface, const DepositShape& shape)
{
    const double dx = surface.voxelSize()[0];
    auto acc = surface.getConstAccessor();
    double added = 0.0;
    forEachRaisedVoxel(acc, dx, surface.background(), shape, [&](const openvdb::Coord&, float old, float updated) {
        added += insideFraction(updated, dx) - insideFraction(old, dx);
    });
    return added * dx * dx * dx;
}

DepositPlan planDeposit(const openvdb::FloatGrid& surface, const DepositShape& shape)
{
    const double dx = surface.voxelSize()[0];
    auto acc = surface.getConstAccessor();
    DepositPlan plan;
    forEachRaisedVoxel(acc, dx, surface.background(), shape, [&](const openvdb::Coord& ijk, float old, float updated) {
        plan.added += insideFraction(updated, dx) - insideFraction(old, dx);
        plan.writes.emplace_back(ijk, updated);
    });
    plan.added *= dx * dx * dx;
    return plan;
}

void applyPlan(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed, const DepositPlan& plan)
{
    auto acc = surface.getAccessor();
    auto mask = changed.getAccessor();
    for (const auto& [ijk, value] : plan.writes) {
        acc.setValue(ijk, value);
        mask.setValueOn(ijk);
    }
}

double applyDeposit(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed, const DepositShape& shape)
{
    const DepositPlan plan = planDeposit(surface, shape);
    applyPlan(surface, changed, plan);
    return plan.added;
}

DrapedLayer::DrapedLayer(const openvdb::FloatGrid& surface, const openvdb::FloatGrid& solid,
                         const openvdb::Vec3d& surfacePoint, double widest, double angleOfRepose, double maxHeight)
    : mSurface(surface), mSolid(solid), mDx(surface.voxelSize()[0]), mBand(surface.background()),
      mMaxHeight(std::clamp(maxHeight, 0.0, double(surface.background()) - 2.0 * surface.voxelSize()[0]))
{
    if (mMaxHeight <= 0.0) return;
    // Voxels within the layer's height plus the re-initialization's reach of the zero crossing are
    // lowered. Deeper inside, lowering would move no crossing; further out in the air, plan() marches
    // the distance from the lowered ones (marchAirAbove). Lowered by the layer's height too, air far
    // above a curved surface sank faster than the surface under it rose, until it formed pockets of
    // snow in mid-air.
    const float reach = mReach = float(mMaxHeight + kReinitReachVoxels * mDx);
    mSurfacePoint = surfacePoint;
    mWidest = widest;
    auto phi = surface.getConstAccessor();
    auto objects = solid.getConstAccessor();
    auto gradient = [](auto& acc, const openvdb::Coord& ijk) {  // central differences, in voxels
        return openvdb::Vec3d(acc.getValue(ijk.offsetBy(1, 0, 0)) - acc.getValue(ijk.offsetBy(-1, 0, 0)),
                              acc.getValue(ijk.offsetBy(0, 1, 0)) - acc.getValue(ijk.offsetBy(0, -1, 0)),
                              acc.getValue(ijk.offsetBy(0, 0, 1)) - acc.getValue(ijk.offsetBy(0, 0, -1)));
    };
    // A voxel's layer is that of its foot, the nearest point of phi_D's zero crossing: its distance
    // from x_s and the slope there. Read at the voxel itself, a slope off the surface (above the rim
    // of an earlier layer, say) tilted with every step of it, and neighbouring voxels were lowered by
    // amounts a voxel apart, which the next layer's slopes read again.
    struct Foot { double distance, stable, slack; };
    auto footOf = [&](const openvdb::Coord& ijk, float old) {
        const openvdb::Vec3d g = gradient(phi, ijk);
        const double len = g.length();
        if (len < 1e-9) return Foot{1e30, 0.0, 0.0};
        const openvdb::Vec3d foot = ijk.asVec3d() - g / len * (double(old) / mDx);  // index space
        openvdb::Vec3d slope;
        for (int axis = 0; axis < 3; ++axis) {
            openvdb::Vec3d lo = foot, hi = foot;
            lo[axis] -= 1.0;
            hi[axis] += 1.0;
            slope[axis] = openvdb::tools::BoxSampler::sample(phi, hi) - openvdb::tools::BoxSampler::sample(phi, lo);
        }
        const double l = slope.length();
        if (l < 1e-9) return Foot{1e30, 0.0, 0.0};
        const double theta = surfaceAngle(slope.z() / l);
        const double stable = ShapeFunction::stableHeight(1.0, theta, angleOfRepose);
        // How steeply a layer may rise here: the slope the limit leaves (less a margin), as a tangent.
        const double psi = std::min(theta - angleOfRepose, 90.0 - angleOfRepose - kRimMarginDeg);
        const double slack = psi > 0.0 ? std::tan(psi * M_PI / 180.0) : 0.0;
        return Foot{(foot * mDx - surfacePoint).length(), stable, slack};
    };
    auto objectAt = [&](const openvdb::Coord& ijk) { return objects.getValue(ijk) <= 0.0f; };

    // The free voxels near the surface joined to x_s through such voxels (never through the air, so
    // never to another surface across a gap).
    openvdb::MaskGrid seenGrid(false), nearGrid(false);
    auto seen = seenGrid.getAccessor();
    auto nearSurface = nearGrid.getAccessor();
    std::vector<openvdb::Coord> frontier, rims;  // rims: voxels near the surface whose foot is past the limit
    const openvdb::Coord base = openvdb::Coord::floor(surfacePoint / mDx);
    for (int i = 0; i < 8; ++i) frontier.push_back(base.offsetBy(i & 1, (i >> 1) & 1, (i >> 2) & 1));
    for (std::size_t next = 0; next < frontier.size(); ++next) {
        const openvdb::Coord ijk = frontier[next];
        if (seen.isValueOn(ijk)) continue;
        seen.setValueOn(ijk);
        const double d = (ijk.asVec3d() * mDx - surfacePoint).length();
        const float old = phi.getValue(ijk);
        if (d >= widest || old < -reach || old > reach || objectAt(ijk)) continue;
        nearSurface.setValueOn(ijk);
        const Foot foot = footOf(ijk, old);
        if (foot.stable > 0.0) mVoxels.push_back({ijk, old, float(foot.distance), float(foot.stable), float(foot.slack)});
        else rims.push_back(ijk);
        for (int axis = 0; axis < 3; ++axis) {
            for (int side = -1; side <= 1; side += 2) {
                openvdb::Coord n = ijk;
                n[axis] += side;
                if (!seen.isValueOn(n)) frontier.push_back(n);
            }
        }
    }
    // The objects' voxels under the new snow, so phi_D stays a distance through the old surface (left
    // as they were, the object's skin stayed near zero under the snow, and OpenVDB's volume measure
    // counted it as surface): those within the reach whose nearest face (read off phi_S) lies against
    // a free voxel of the layer. The voxels of a wall nearer its other face keep their values: the
    // layer never comes out on that face.
    openvdb::MaskGrid candidates(nearGrid);
    openvdb::tools::dilateActiveValues(candidates.tree(), int(std::ceil(reach / mDx)),
                                       openvdb::tools::NN_FACE_EDGE_VERTEX, openvdb::tools::IGNORE_TILES);
    for (auto it = candidates.cbeginValueOn(); it; ++it) {
        const openvdb::Coord ijk = it.getCoord();
        const float old = phi.getValue(ijk);
        const double d = (ijk.asVec3d() * mDx - surfacePoint).length();
        if (!objectAt(ijk) || old < -reach || d >= widest) continue;
        const openvdb::Vec3d outward = gradient(objects, ijk);
        if (outward.length() < 1e-9) continue;
        const openvdb::Vec3d n = outward / outward.length();
        const double depth = -double(objects.getValue(ijk)) / mDx;
        bool under = false;  // the first free voxel past the nearest face, along the normal, is the layer's
        for (double past = 0.5; past <= 2.0 && !under; past += 0.5) {
            const openvdb::Coord q = openvdb::Coord::round(ijk.asVec3d() + n * (depth + past));
            if (objectAt(q)) continue;
            under = nearSurface.isValueOn(q);
            break;
        }
        if (!under) continue;
        const Foot foot = footOf(ijk, old);
        if (foot.stable > 0.0) mVoxels.push_back({ijk, old, float(foot.distance), float(foot.stable), float(foot.slack)});
    }
    taperAtRims(rims);
}

void DrapedLayer::taperAtRims(const std::vector<openvdb::Coord>& rims)
{
    // The highest layer each voxel may take so that the new surface nowhere rises faster than the limit
    // allows from a rim (a voxel whose foot is past the limit): the shortest path from a rim, each step
    // weighed by the tangent of the slope the limit leaves there (26-neighbour Dijkstra over the
    // layer's voxels). Without it a layer ended sideways in a step as high as itself where the surface
    // steepens: at a ground's edge, layer on layer, the snow stood in a vertical wall flush with the
    // edge (16% of a flat slab's snow surface past the limit); and on a face just inside the limit a
    // layer may only thicken as slowly as the little slope left there lets it.
    openvdb::FloatGrid slackGrid(0.0f), heightGrid(std::numeric_limits<float>::max());
    auto slack = slackGrid.getAccessor();
    auto highest = heightGrid.getAccessor();
    for (const Voxel& v : mVoxels) {
        slack.setValue(v.ijk, v.slack);
        highest.setValue(v.ijk, std::numeric_limits<float>::max());
    }
    NearestFirst queue;
    for (const openvdb::Coord& ijk : rims) {
        highest.setValue(ijk, 0.0f);
        slack.setValueOn(ijk, 0.0f);
        queue.emplace(0.0f, ijk);
    }
    const float dx = float(mDx);
    while (!queue.empty()) {
        const auto [h, ijk] = queue.top();
        queue.pop();
        if (h > highest.getValue(ijk)) continue;
        const float here = slack.getValue(ijk);
        for (int i = -1; i <= 1; ++i) {
            for (int j = -1; j <= 1; ++j) {
                for (int k = -1; k <= 1; ++k) {
                    const openvdb::Coord n = ijk.offsetBy(i, j, k);
                    if ((i == 0 && j == 0 && k == 0) || !highest.isValueOn(n)) continue;
                    const float step = dx * float(std::sqrt(double(i * i + j * j + k * k)));
                    const float next = h + step * 0.5f * (here + slack.getValue(n));
                    if (next < highest.getValue(n)) {
                        highest.setValue(n, next);
                        queue.emplace(next, n);
                    }
                }
            }
        }
    }
    for (Voxel& v : mVoxels) v.rim = highest.getValue(v.ijk);
}

template<typename Body>
void DrapedLayer::forEachLowered(double radius, double alpha, double height, Body&& body) const
{
    const ShapeFunction unit{radius, 1.0, alpha};
    for (const Voxel& v : mVoxels) {
        if (double(v.distance) >= radius) continue;
        const double lowered = double(v.old) - std::min({height, double(v.stable) * radius, double(v.rim)}) * unit(v.distance);
        if (lowered < double(v.old)) body(v, float(std::max(lowered, -double(mBand))));
    }
}

double DrapedLayer::measure(double radius, double alpha, double height) const
{
    double added = 0.0;
    forEachLowered(radius, alpha, height, [&](const Voxel& v, float updated) {
        added += insideFraction(updated, mDx) - insideFraction(v.old, mDx);
    });
    return added * mDx * mDx * mDx;
}

void DrapedLayer::marchAirAbove(DepositPlan& plan, openvdb::FloatGrid& lowered) const
{
    // Fast marching (|grad phi| = 1, first-order upwind updates) outwards from the lowered voxels
    // through the free voxels past the reach, as far as the band: what was left alone there would
    // have jumped by the layer's height just above the new surface, and where layers piled up past the
    // band's width the band had no voxels above the snow at all (OpenVDB's volume measure, which
    // weighs the gradient at the crossing, then counted two or three times the snow).
    auto phi = mSurface.getConstAccessor();
    auto objects = mSolid.getConstAccessor();
    auto written = lowered.getAccessor();
    auto value = [&](const openvdb::Coord& ijk) { return written.isValueOn(ijk) ? written.getValue(ijk) : phi.getValue(ijk); };
    NearestFirst queue;
    for (const auto& [ijk, v] : plan.writes) queue.emplace(v, ijk);
    const float band = 0.999f * mBand;
    std::vector<openvdb::Coord> air;
    while (!queue.empty()) {
        const auto [v, ijk] = queue.top();
        queue.pop();
        if (v > value(ijk)) continue;  // superseded
        for (int axis = 0; axis < 3; ++axis) {
            for (int side = -1; side <= 1; side += 2) {
                openvdb::Coord n = ijk;
                n[axis] += side;
                const float old = phi.getValue(n);
                if (old <= mReach || objects.getValue(n) <= 0.0f || (n.asVec3d() * mDx - mSurfacePoint).length() >= mWidest) continue;
                double upwind[3];
                for (int a = 0; a < 3; ++a) {
                    openvdb::Coord lo = n, hi = n;
                    lo[a] -= 1;
                    hi[a] += 1;
                    // A neighbour inside the snow puts the crossing between it and n: n is at most a
                    // voxel out, never inside (a negative upwind value grew a lip of snow into the air
                    // past a ground's edge).
                    upwind[a] = std::max(std::min(value(lo), value(hi)), 0.0f);
                }
                const float u = float(eikonalUpdate(upwind, mDx));
                if (u >= std::min(value(n), band)) continue;
                if (!written.isValueOn(n)) air.push_back(n);
                written.setValue(n, u);
                queue.emplace(u, n);
            }
        }
    }
    for (const openvdb::Coord& ijk : air) plan.writes.emplace_back(ijk, written.getValue(ijk));
}

DepositPlan DrapedLayer::plan(double radius, double alpha, double height) const
{
    DepositPlan plan;
    openvdb::FloatGrid lowered(mBand);
    auto written = lowered.getAccessor();
    forEachLowered(radius, alpha, height, [&](const Voxel& v, float updated) {
        plan.added += insideFraction(updated, mDx) - insideFraction(v.old, mDx);
        plan.writes.emplace_back(v.ijk, updated);
        written.setValue(v.ijk, updated);
    });
    marchAirAbove(plan, lowered);
    plan.added *= mDx * mDx * mDx;
    return plan;
}

namespace {

/// Origins of the leaves holding @a changed's voxels and every voxel within @a reach of them (the
/// WENO stencil's), found leaf by leaf: a neighbour leaf is needed only on the sides where active voxels
/// lie within @a reach of the leaf's face.
std::vector<openvdb::Coord> haloLeaves(const openvdb::MaskTree& changed, int reach)
{
    constexpr int dim = int(openvdb::MaskTree::LeafNodeType::DIM);
    std::vector<openvdb::Coord> origins;
    for (auto leaf = changed.cbeginLeaf(); leaf; ++leaf) {
        openvdb::CoordBBox active;  // empty; expanded to the leaf's active voxels
        leaf->evalActiveBoundingBox(active, true);
        if (active.empty()) continue;
        const openvdb::Coord o = leaf->origin();
        int lo[3], hi[3];
        for (int a = 0; a < 3; ++a) {
            lo[a] = active.min()[a] - o[a] < reach ? -1 : 0;
            hi[a] = o[a] + dim - 1 - active.max()[a] < reach ? 1 : 0;
        }
        for (int i = lo[0]; i <= hi[0]; ++i)
            for (int j = lo[1]; j <= hi[1]; ++j)
                for (int k = lo[2]; k <= hi[2]; ++k) origins.push_back(o.offsetBy(i * dim, j * dim, k * dim));
    }
    std::sort(origins.begin(), origins.end());
    origins.erase(std::unique(origins.begin(), origins.end()), origins.end());
    return origins;
}

/// Switch off the voxels of @a mask where |phi| > @a reach, leaf by leaf in parallel (values only; the
/// topology stays, so no two tasks touch one node).
void keepNearZeroCrossing(openvdb::MaskTree& mask, const openvdb::FloatTree& phi, float reach)
{
    if (!(reach < std::numeric_limits<float>::max())) return;
    openvdb::tree::LeafManager<openvdb::MaskTree> leaves(mask);
    leaves.foreach([&](openvdb::MaskTree::LeafNodeType& leaf, std::size_t) {
        const openvdb::FloatTree::LeafNodeType* values = phi.probeConstLeaf(leaf.origin());
        if (!values) {
            leaf.setValuesOff();
            return;
        }
        for (openvdb::Index i = 0; i < openvdb::MaskTree::LeafNodeType::SIZE; ++i) {
            if (leaf.isValueOn(i) && std::abs(values->getValue(i)) > reach) leaf.setValueOff(i);
        }
    });
    openvdb::tools::pruneInactive(mask);
}

} // namespace

MaskedReinitializer::MaskedReinitializer(const openvdb::FloatGrid& surface, int iterations, double reachVoxels)
    : mLocal(openvdb::FloatGrid::create(surface.background())), mIterations(iterations),
      mReach(float(std::min(reachVoxels * surface.voxelSize()[0], double(std::numeric_limits<float>::max()))))
{
    mLocal->setTransform(surface.transform().copy());
    mLocal->setGridClass(openvdb::GRID_LEVEL_SET);
}

std::size_t MaskedReinitializer::operator()(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed,
                                            Interrupter* interrupter)
{
    using LeafT = openvdb::FloatTree::LeafNodeType;
    if (changed.tree().empty()) return 0;
    // Upwind differences of the changed voxels' neighbours change too.
    openvdb::tools::dilateActiveValues(changed.tree(), 1, openvdb::tools::NN_FACE,
                                       openvdb::tools::IGNORE_TILES);
    changed.tree().topologyIntersection(surface.tree());
    keepNearZeroCrossing(changed.tree(), surface.tree(), mReach);
    const std::size_t voxels = changed.tree().activeVoxelCount();

    // LevelSetTracker::normalize(mask) walks and double-buffers every leaf of the grid it is given, on
    // every call. So it is given a grid holding only the changed leaves plus a halo for its WENO stencil
    // (3 voxels); the cost then follows the changed region, not the whole band. The last call's leaves
    // go; its upper nodes and tiles stay (a tile is read only where this call sets it again).
    std::vector<LeafT*> stale;
    mLocal->tree().stealNodes(stale, surface.background(), false);
    for (LeafT* leaf : stale) delete leaf;
    const std::vector<openvdb::Coord> origins = haloLeaves(changed.tree(), 3);
    // Leaves are copied in parallel, then linked in serially (tree topology is not thread-safe).
    std::vector<LeafT*> copies(origins.size(), nullptr);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, origins.size(), 16), [&](const tbb::blocked_range<std::size_t>& r) {
        const auto acc = surface.getConstAccessor();
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            if (const LeafT* source = acc.probeConstLeaf(origins[i])) copies[i] = new LeafT(*source);
        }
    });
    auto& local = mLocal->tree();
    for (std::size_t i = 0; i < origins.size(); ++i) {
        if (copies[i]) {
            local.addLeaf(copies[i]);
        } else {  // inside or outside a tile: keep its sign for the stencil
            local.addTile(1, origins[i], surface.tree().getValue(origins[i]), false);
        }
    }
    openvdb::tools::LevelSetTracker<openvdb::FloatGrid, openvdb::util::NullInterrupter> tracker(*mLocal,
                                                                                              interrupter);
    tracker.setNormCount(mIterations);
    tracker.normalize(&changed.tree());
    throwIfCanceled(interrupter);

    // Back into phi_D, in parallel: each changed leaf is written by one task, and no leaf is added.
    openvdb::tree::LeafManager<const openvdb::MaskTree> changedLeaves(changed.tree());
    changedLeaves.foreach([&](const openvdb::MaskTree::LeafNodeType& leaf, std::size_t) {
        LeafT* target = surface.tree().probeLeaf(leaf.origin());
        const LeafT* source = local.probeConstLeaf(leaf.origin());
        if (!target || !source) return;
        for (auto it = leaf.cbeginValueOn(); it; ++it) target->setValueOnly(it.pos(), source->getValue(it.pos()));
    });
    return voxels;
}

std::size_t reinitializeChanged(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed, int iterations)
{
    return MaskedReinitializer(surface, iterations)(surface, changed);
}

} // namespace snow::_internal
