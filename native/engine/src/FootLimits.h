// Internal: the slope at a draped layer's foot and what it allows the layer (DrapedLayer.cc).
#pragma once

#include <openvdb/openvdb.h>

#include <algorithm>
#include <cmath>
#include <utility>

namespace snow::_internal {

/// The slope of @a values' trilinear interpolation at @a xyz (index space) read a voxel either side along
/// each axis, T(xyz + e_a) - T(xyz - e_a): the trilinear interpolation at xyz of the grid's central
/// differences, the same sum, from the 32 values round xyz's cell read once (the six samples it
/// replaces read 48, with 42 interpolations; a draped layer's feet took a quarter of its time). They are
/// read as twelve runs along z (@a values' zRun(ijk, n, out): the n values from ijk up), four of four
/// through the cell and eight of two past its x and y faces: a run within one leaf-sized block is one
/// lookup (32 lookups, one a value, were most of a foot's time).
template<typename ValuesT>
openvdb::Vec3d centralSlope(const ValuesT& values, const openvdb::Vec3d& xyz)
{
    const openvdb::Coord ijk(int(std::floor(xyz[0])), int(std::floor(xyz[1])), int(std::floor(xyz[2])));
    const openvdb::Vec3d uvw = xyz - ijk.asVec3d();
    float cell[2][2][2];
    // past[axis][side][b][c]: the value a voxel past the cell along axis, on its low (side 0) or high
    // (1) face, at the face's corner (b, c) in the other two axes' order.
    float past[3][2][2][2];
    for (int a = 0; a < 2; ++a) {
        for (int b = 0; b < 2; ++b) {
            float run[4];
            values.zRun(ijk.offsetBy(a, b, -1), 4, run);
            past[2][0][a][b] = run[0], cell[a][b][0] = run[1], cell[a][b][1] = run[2], past[2][1][a][b] = run[3];
        }
    }
    for (int side = 0; side < 2; ++side) {
        const int at = side ? 2 : -1;
        for (int b = 0; b < 2; ++b) {
            values.zRun(ijk.offsetBy(at, b, 0), 2, past[0][side][b]);
            values.zRun(ijk.offsetBy(b, at, 0), 2, past[1][side][b]);
        }
    }
    // The central differences at the cell's corners, g[axis][x][y][z], and their interpolation.
    float g[3][2][2][2];
    for (int b = 0; b < 2; ++b) {
        for (int c = 0; c < 2; ++c) {
            g[0][0][b][c] = cell[1][b][c] - past[0][0][b][c];
            g[0][1][b][c] = past[0][1][b][c] - cell[0][b][c];
            g[1][b][0][c] = cell[b][1][c] - past[1][0][b][c];
            g[1][b][1][c] = past[1][1][b][c] - cell[b][0][c];
            g[2][b][c][0] = cell[b][c][1] - past[2][0][b][c];
            g[2][b][c][1] = past[2][1][b][c] - cell[b][c][0];
        }
    }
    openvdb::Vec3d slope(0.0);
    for (int a = 0; a < 2; ++a) {
        const double wa = a ? uvw[0] : 1.0 - uvw[0];
        for (int b = 0; b < 2; ++b) {
            const double wab = wa * (b ? uvw[1] : 1.0 - uvw[1]);
            for (int c = 0; c < 2; ++c) {
                const double w = wab * (c ? uvw[2] : 1.0 - uvw[2]);
                for (int axis = 0; axis < 3; ++axis) slope[axis] += w * double(g[axis][a][b][c]);
            }
        }
    }
    return slope;
}

/// What a foot allows a layer, from the surface's slope there, theta = asin(nz) degrees (nz the unit
/// normal's z): the highest stable layer per unit of radius, ShapeFunction::stableHeight(1, theta, aor),
/// and the slack, the tangent of the slope the limit leaves, tan(min(theta - aor, 90 - aor - margin))
/// (0 where that is not positive). By tan(theta - aor)'s angle-difference identity, not an asin and two
/// tangents a voxel (a tenth of a layer's feet).
class FootLimits
{
public:
    FootLimits(double angleOfRepose, double marginDeg)
        : mCos(std::cos(angleOfRepose * M_PI / 180.0)), mSin(std::sin(angleOfRepose * M_PI / 180.0)),
          mCapped(90.0 - angleOfRepose - marginDeg > 0.0), mCap(std::tan((90.0 - angleOfRepose - marginDeg) * M_PI / 180.0)),
          mCapSine(std::cos(marginDeg * M_PI / 180.0))
    {
    }
    /// {stable, slack} for a normal's z component @a nz.
    std::pair<double, double> at(double nz) const
    {
        nz = std::clamp(nz, -1.0, 1.0);
        const double c = std::sqrt(std::max(1.0 - nz * nz, 0.0));
        const double sine = nz * mCos - c * mSin, cosine = c * mCos + nz * mSin;  // of theta - aor
        if (sine <= 0.0) return {0.0, 0.0};
        const double t = cosine > 1e-12 ? sine / cosine : 1e12;  // theta - aor < 90: cosine > 0
        // theta >= 90 - margin where nz >= cos(margin): the slack's cap binds.
        return {std::min(1.0, t), !mCapped ? 0.0 : nz >= mCapSine ? mCap : t};
    }

private:
    double mCos, mSin;
    bool mCapped;     ///< 90 - aor - margin > 0: any slack at all
    double mCap;      ///< tan(90 - aor - margin)
    double mCapSine;  ///< cos(margin)
};

} // namespace snow::_internal
