// Internal: the local level-set raise of one deposit, F_s over the tangent plane bounded to its sphere
// (Deposit.h): its dry run, its plan and its writes' entry point; the draped layer is DrapedLayer.cc's.
#include "Deposit.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <utility>
#include <vector>

namespace snow::_internal {

namespace {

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

/// The voxels RaisedVoxels visits (and reads) for @a shape with @a margin: its box.
openvdb::CoordBBox raisedVoxelBox(const DepositShape& shape, double margin, double dx)
{
    return voxelsWithin(shape.centre, shape.profile.r + margin, dx);
}

/// Every voxel within @a margin of the deposit's sphere whose value the union with @a shape lowers, but
/// those whose value is @a deepest or less and those whose old and new values are both @a highest or
/// more: body(ijk, old, new), the new value no lower than -@a band; an x slice of the box at a time, so
/// that big shapes can be taken slice by slice side by side (bySlices()).
class RaisedVoxels
{
public:
    RaisedVoxels(double dx, float band, double margin, double deepest, double highest, const DepositShape& shape)
        : mShape(shape), mDx(dx), mBand(band), mReach(shape.profile.r + margin), mDeepest(deepest), mHighest(highest),
          mBox(raisedVoxelBox(shape, margin, dx))
    {
        // Where the graph of F_s alone puts the new value at @a highest or more: shapeDistance()'s graph
        // term, (z - F(d)) / sqrt(1 + F'(d)^2), is at least (z - F(0)) / sqrt(1 + (h / r)^2) above F's
        // top.
        const ShapeFunction& f = shape.profile;
        const double steepest = f.r > 0.0 ? f.h / f.r : 0.0;
        mGraphAbove = f(0.0) + highest * std::sqrt(1.0 + steepest * steepest);
    }
    const openvdb::CoordBBox& box() const { return mBox; }

    /// The voxels of the slice at x = @a x, by z-lines in y order.
    template<typename AccessorT, typename Body>
    void slice(AccessorT& acc, int x, Body&& body) const
    {
        const openvdb::Vec3d c = mShape.centre;
        const openvdb::Coord lo = mBox.min(), hi = mBox.max();
        openvdb::Coord ijk(x, 0, 0);
        for (ijk[1] = lo[1]; ijk[1] <= hi[1]; ++ijk[1]) {
            // Only the part of the z-line within the sphere (a voxel more either way, the exact test
            // below decides): the box's corners, nearly half its voxels, were each visited to be left
            // out.
            const double wx = ijk[0] * mDx - c[0], wy = ijk[1] * mDx - c[1];
            const double rest = mReach * mReach - (wx * wx + wy * wy);
            if (rest < 0.0) continue;
            const double half = std::sqrt(rest);
            const int first = std::max(lo[2], int(std::floor((c[2] - half) / mDx)) - 1);
            const int last = std::min(hi[2], int(std::ceil((c[2] + half) / mDx)) + 1);
            for (ijk[2] = first; ijk[2] <= last; ++ijk[2]) {
                const openvdb::Vec3d w = ijk.asVec3d() * mDx - c;
                const double d2 = w.lengthSqr();
                if (d2 > mReach * mReach) continue;
                const float old = acc.getValue(ijk);
                if (double(old) <= mDeepest) continue;
                if (double(old) >= mHighest && w.dot(mShape.normal) >= mGraphAbove) continue;
                // The shape's distance is at least the sphere's: most voxels are rejected on that alone.
                const double sphere = std::sqrt(d2) - mShape.profile.r;
                if (sphere >= double(old)) continue;
                const double phi = shapeDistance(w, sphere, mShape);
                if (phi >= double(old)) continue;
                body(ijk, old, float(std::max(phi, -double(mBand))));
            }
        }
    }

    /// Whether the box is wide enough to be taken by slices side by side: a Figure 11 deposit's (40-70
    /// voxels across) are, each a serial sum that kept the other thread idle; a Figure 9 one's (6-25)
    /// are not, and are many to a round of plans anyway.
    bool bySlices() const { return mBox.dim()[0] >= kParallelSlices; }

    /// @a each(slice, ijk, old, new) for every voxel, the slices side by side (slice counts from 0).
    template<typename Body>
    void forEachBySlices(const openvdb::FloatGrid& surface, Body&& each) const
    {
        tbb::parallel_for(tbb::blocked_range<int>(0, mBox.dim()[0], 1), [&](const tbb::blocked_range<int>& r) {
            auto acc = surface.getConstAccessor();
            for (int k = r.begin(); k != r.end(); ++k) {
                slice(acc, mBox.min()[0] + k, [&](const openvdb::Coord& ijk, float old, float updated) { each(k, ijk, old, updated); });
            }
        });
    }

private:
    static constexpr int kParallelSlices = 32;
    const DepositShape& mShape;
    double mDx;
    float mBand;
    double mReach, mDeepest, mHighest, mGraphAbove = 0.0;
    openvdb::CoordBBox mBox;
};

/// measureDeposit()'s margin past the sphere: see there.
double measureMargin(double dx) { return 0.5 * dx; }

} // namespace

openvdb::CoordBBox measureReads(const openvdb::FloatGrid& surface, const DepositShape& shape)
{
    const double dx = surface.voxelSize()[0];
    return raisedVoxelBox(shape, measureMargin(dx), dx);
}

openvdb::CoordBBox planReads(const openvdb::FloatGrid& surface, const DepositShape& shape)
{
    return raisedVoxelBox(shape, surface.background(), surface.voxelSize()[0]);
}

double measureDeposit(const openvdb::FloatGrid& surface, const DepositShape& shape)
{
    const double dx = surface.voxelSize()[0];
    auto acc = surface.getConstAccessor();
    double added = 0.0;
    // Only voxels whose new value is below half a voxel change insideFraction(), and the shape's value
    // is at least the sphere's, |w| - r: half a voxel's margin past the sphere holds all of them (the same
    // sum, bit for bit, as over the band's reach, whose other voxels add 0.0 - 0.0: their old value is
    // above the new). On the Figure 9 sphere (r = 2.9 voxels, band 5) a dry run visits about a twelfth of
    // the voxels a write does, and 0.7 times those a whole voxel's margin visited. Nor do the voxels half a
    // voxel or more inside, lowered or not (1.0 - 1.0): left out before their shape is computed, they
    // were half the sphere's voxels and most of a dry run's time.
    // Nor those whose old and new values are both half a voxel or more out (0.0 - 0.0 too): the air
    // above the shape's top, where the shape's distance (a square root and a division) was computed to
    // add nothing; on the Figure 11 armadillo 14% of the sphere's voxels, a quarter of the shapes
    // computed. The bound has a margin past half a voxel for the roundings (the new value is rounded
    // to a float).
    const double outside = 0.5 * dx * (1.0 + 1e-6);
    const RaisedVoxels raised(dx, surface.background(), measureMargin(dx), -0.5 * dx, outside, shape);
    if (!raised.bySlices()) {
        for (int x = raised.box().min()[0]; x <= raised.box().max()[0]; ++x) {
            raised.slice(acc, x, [&](const openvdb::Coord&, float old, float updated) { added += insideGain(old, updated, dx); });
        }
        return added * dx * dx * dx;
    }
    // Each slice's terms kept, then summed in the serial order: the same sum, bit for bit.
    std::vector<std::vector<double>> gained(std::size_t(raised.box().dim()[0]));
    raised.forEachBySlices(surface, [&](int k, const openvdb::Coord&, float old, float updated) {
        gained[std::size_t(k)].push_back(insideGain(old, updated, dx));
    });
    for (const std::vector<double>& terms : gained) {
        for (const double g : terms) added += g;
    }
    return added * dx * dx * dx;
}

DepositPlan planDeposit(const openvdb::FloatGrid& surface, const DepositShape& shape)
{
    const double dx = surface.voxelSize()[0];
    auto acc = surface.getConstAccessor();
    DepositPlan plan;
    // The new surface lies within r; its band within r + band.
    const RaisedVoxels raised(dx, surface.background(), surface.background(), -std::numeric_limits<double>::infinity(),
                              std::numeric_limits<double>::infinity(), shape);
    if (!raised.bySlices()) {
        for (int x = raised.box().min()[0]; x <= raised.box().max()[0]; ++x) {
            raised.slice(acc, x, [&](const openvdb::Coord& ijk, float old, float updated) {
                plan.added += insideGain(old, updated, dx);
                plan.writes.emplace_back(ijk, updated);
            });
        }
        plan.added *= dx * dx * dx;
        return plan;
    }
    // Each slice's writes and terms kept, then joined and summed in the serial order: the same plan.
    struct Slice
    {
        std::vector<std::pair<openvdb::Coord, float>> writes;
        std::vector<double> gained;
    };
    std::vector<Slice> slices(std::size_t(raised.box().dim()[0]));
    raised.forEachBySlices(surface, [&](int k, const openvdb::Coord& ijk, float old, float updated) {
        Slice& slice = slices[std::size_t(k)];
        slice.gained.push_back(insideGain(old, updated, dx));
        slice.writes.emplace_back(ijk, updated);
    });
    std::size_t count = 0;
    for (const Slice& slice : slices) count += slice.writes.size();
    plan.writes.reserve(count);
    for (const Slice& slice : slices) {
        plan.writes.insert(plan.writes.end(), slice.writes.begin(), slice.writes.end());
        for (const double g : slice.gained) plan.added += g;
    }
    plan.added *= dx * dx * dx;
    return plan;
}

double applyDeposit(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed, const DepositShape& shape)
{
    const DepositPlan plan = planDeposit(surface, shape);
    applyPlan(surface, changed, plan);
    return plan.added;
}

} // namespace snow::_internal
