// Internal: what the slope at a draped layer's foot allows the layer (DrapedLayer, Deposit.cc).
#pragma once

#include <algorithm>
#include <cmath>
#include <utility>

namespace snow::_internal {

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
