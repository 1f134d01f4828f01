// Internal: trilinear value, gradient and closest point of phi_D at world points, one probe per task
// (OpenVDB stencils hold an accessor, which must not be shared between threads).
#pragma once

#include "CollisionField.h"

#include <openvdb/math/Stencils.h>
#include <openvdb/openvdb.h>

#include <limits>
#include <optional>

namespace snow::_internal {

class SurfaceProbe
{
public:
    explicit SurfaceProbe(const openvdb::FloatGrid& grid)
        : mStencil(grid), mInvDx(1.0 / grid.voxelSize()[0]) {}

    /// Reads @a grid, a narrow band, and @a coarse (if not null) where the band has only its clamped
    /// background: every query then reads distances as far as the coarse band reaches.
    SurfaceProbe(const openvdb::FloatGrid& grid, const CollisionField* coarse)
        : mStencil(grid), mInvDx(1.0 / grid.voxelSize()[0])
    {
        if (!coarse) return;
        mCoarse.emplace(coarse->grid());
        mInvH = 1.0 / coarse->grid().voxelSize()[0];
        mTrust = coarse->trust();
        mMaxStep = coarse->maxStep();
    }

    /// From now on every voxel of the fine grid a query reads widens @a reads (null: no record): a
    /// deposit's plan is kept only if no deposit written after the state it read touched what it read
    /// (Buildup.cc's speculative rounds). The coarse field is not recorded: it does not change while
    /// deposits are planned.
    void recordReads(openvdb::CoordBBox* reads) { mReads = reads; }

    /// phi at a world point.
    double value(const openvdb::Vec3d& p)
    {
        const double fine = fineValue(p);
        if (!mCoarse || std::abs(fine) < mTrust) return fine;
        const openvdb::Vec3d coarse = p * mInvH;
        mCoarse->moveTo(coarse);
        return farther(fine, mCoarse->interpolation(coarse));
    }

    /// phi and its world-space gradient at a world point, in one stencil lookup (two past the fine band).
    double valueAndGradient(const openvdb::Vec3d& p, openvdb::Vec3d& gradient)
    {
        const openvdb::Vec3d xyz = p * mInvDx;
        moveFineTo(xyz);
        const double fine = mStencil.interpolation(xyz);
        if (!mCoarse || std::abs(fine) < mTrust) {
            gradient = mStencil.gradient(xyz);
            return fine;
        }
        const openvdb::Vec3d coarse = p * mInvH;
        mCoarse->moveTo(coarse);
        gradient = mCoarse->gradient(coarse);
        return farther(fine, mCoarse->interpolation(coarse));
    }

    /// The longest step a package may take from a point where value() read @a phi and still be sure to
    /// meet the fine band before any surface: unbounded inside the fine band or without a coarse field.
    double maxStep(double phi) const
    {
        return mCoarse && std::abs(phi) >= mTrust ? mMaxStep : std::numeric_limits<double>::infinity();
    }

    /// Closest point transform x - phi grad/|grad|, iterated since phi is only approximately a distance;
    /// returns false where the gradient vanishes. @a normal is the unit normal at the result. Steps on
    /// the coarse field (from past the fine band) come on top of @a iterations: they only bring x into
    /// the band, with the coarse field's error, and the fine steps after them are what converge.
    bool closestPoint(openvdb::Vec3d& x, openvdb::Vec3d& normal, int iterations = 3)
    {
        for (int i = 0, coarse = 0; i < iterations; ++i) {
            openvdb::Vec3d g;
            const bool far = mCoarse && std::abs(fineValue(x)) >= mTrust;
            if (far && coarse < kMaxCoarseSteps) ++coarse, --i;
            const double phi = valueAndGradient(x, g);
            const double len = g.length();
            if (len < 1e-6) return false;
            normal = g / len;
            x -= normal * phi;
            if (std::abs(phi) < 1e-4 * mStencil.grid().voxelSize()[0]) break;
        }
        openvdb::Vec3d g;
        valueAndGradient(x, g);
        const double len = g.length();
        if (len < 1e-6) return false;
        normal = g / len;
        return true;
    }

    /// The surface's normal at the scale @a radius around the surface point @a x (unit normal @a n): the
    /// normal of the plane through the surface points nearest to 8 points on the circle of that radius
    /// in its tangent plane (Newell's polygon normal), leaving out points whose normal is more than 45
    /// degrees from @a n (a rounded corner, a wall). It sees through bumps smaller than the circle: the
    /// flank of a fresh deposit on level ground reads level, a small ledge on a wall as the wall, and a
    /// table's border stays level (a mean of the gradients round the circle tilted it by 20 degrees).
    openvdb::Vec3d meanNormal(const openvdb::Vec3d& x, const openvdb::Vec3d& n, double radius)
    {
        const openvdb::Vec3d axis = std::abs(n.x()) < 0.9 ? openvdb::Vec3d(1, 0, 0) : openvdb::Vec3d(0, 1, 0);
        const openvdb::Vec3d e1 = (axis - n * axis.dot(n)).unit(), e2 = n.cross(e1);
        openvdb::Vec3d ring[8], sum(0.0);
        int count = 0;
        for (int k = 0; k < 8; ++k) {
            const double a = M_PI * k / 4.0;
            openvdb::Vec3d q = x + (e1 * std::cos(a) + e2 * std::sin(a)) * radius, qn;
            if (closestPoint(q, qn, 2) && qn.dot(n) > 0.7) ring[count++] = q;  // not a corner or a wall
        }
        for (int k = 0; k < count; ++k) sum += (ring[k] - x).cross(ring[(k + 1) % count] - x);
        const double len = sum.length();
        if (count < 3 || len < 1e-12) return n;
        return sum.dot(n) >= 0.0 ? sum / len : -sum / len;
    }

private:
    static constexpr int kMaxCoarseSteps = 2;

    double fineValue(const openvdb::Vec3d& p)
    {
        const openvdb::Vec3d xyz = p * mInvDx;
        moveFineTo(xyz);
        return mStencil.interpolation(xyz);
    }

    /// The box stencil reads the cell's eight corners, floor(xyz) to floor(xyz) + (1, 1, 1).
    void moveFineTo(const openvdb::Vec3d& xyz)
    {
        mStencil.moveTo(xyz);
        if (mReads) {
            const openvdb::Coord ijk = openvdb::Coord::floor(xyz);
            mReads->expand(openvdb::CoordBBox(ijk, ijk.offsetBy(1)));
        }
    }

    /// Past the fine band's trusted width the true distance is at least the fine value's: the coarse
    /// value, never nearer the surface than that (its interpolation error, or snow it has not seen).
    static double farther(double fine, double coarse)
    {
        return fine >= 0.0 ? std::max(fine, coarse) : std::min(fine, coarse);
    }

    openvdb::math::BoxStencil<const openvdb::FloatGrid> mStencil;
    double mInvDx;
    std::optional<openvdb::math::BoxStencil<const openvdb::FloatGrid>> mCoarse;
    double mInvH = 0.0, mTrust = 0.0, mMaxStep = 0.0;
    openvdb::CoordBBox* mReads = nullptr;
};

} // namespace snow::_internal
