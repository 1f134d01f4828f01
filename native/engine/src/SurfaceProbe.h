// Internal: trilinear value, gradient and closest point of phi_D at world points, one probe per task
// (OpenVDB stencils hold an accessor, which must not be shared between threads).
#pragma once

#include <openvdb/math/Stencils.h>
#include <openvdb/openvdb.h>

namespace snow::_internal {

class SurfaceProbe
{
public:
    explicit SurfaceProbe(const openvdb::FloatGrid& grid)
        : mStencil(grid), mInvDx(1.0 / grid.voxelSize()[0]) {}

    /// phi at a world point.
    double value(const openvdb::Vec3d& p)
    {
        const openvdb::Vec3d xyz = p * mInvDx;
        mStencil.moveTo(xyz);
        return mStencil.interpolation(xyz);
    }

    /// phi and its world-space gradient at a world point, in one stencil lookup.
    double valueAndGradient(const openvdb::Vec3d& p, openvdb::Vec3d& gradient)
    {
        const openvdb::Vec3d xyz = p * mInvDx;
        mStencil.moveTo(xyz);
        gradient = mStencil.gradient(xyz);
        return mStencil.interpolation(xyz);
    }

    /// Closest point transform x - phi grad/|grad|, iterated since phi is only approximately a distance;
    /// returns false where the gradient vanishes. @a normal is the unit normal at the result.
    bool closestPoint(openvdb::Vec3d& x, openvdb::Vec3d& normal, int iterations = 3)
    {
        for (int i = 0; i < iterations; ++i) {
            openvdb::Vec3d g;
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

private:
    openvdb::math::BoxStencil<const openvdb::FloatGrid> mStencil;
    double mInvDx;
};

} // namespace snow::_internal
