// The deposit shape F_s of paper section 4.5: radially symmetric about the surface normal, a parabola
// P on [0, alpha r) joined with equal value and slope to a line L on [alpha r, r], zero beyond.
#pragma once

#include <algorithm>
#include <cmath>

namespace snow {

/// F_s for one deposit: radius r, height h (<= r) and smoothing alpha in (0, 1].
struct ShapeFunction
{
    double r = 1.0;
    double h = 1.0;
    double alpha = 0.8;

    /// Height above the tangent plane at distance @a d from the axis.
    double operator()(double d) const
    {
        if (d < alpha * r) return -(h / (2.0 * alpha * r * r)) * d * d + h * (1.0 - alpha / 2.0);
        if (d <= r) return -(h / r) * d + h;
        return 0.0;
    }

    /// dF/dd; its steepest value, -h/r on the linear part, is what the stability bound limits.
    double slope(double d) const
    {
        if (d < alpha * r) return -(h / (alpha * r * r)) * d;
        if (d <= r) return -h / r;
        return 0.0;
    }

    /// C_alpha = alpha^2 (1 - 3 alpha / 4) + (1 + alpha^2 (2 alpha - 3)) / 3; C_0 = 1/3 (a cone).
    static double volumeFactor(double alpha)
    {
        const double a2 = alpha * alpha;
        return a2 * (1.0 - 0.75 * alpha) + (1.0 + a2 * (2.0 * alpha - 3.0)) / 3.0;
    }

    /// V_s = pi h r^2 C_alpha, the volume between F_s and the tangent plane.
    double volume() const { return M_PI * h * r * r * volumeFactor(alpha); }

    /// h_AOR = r tan(theta - theta_AOR), clamped to [0, r] so the shape fits its domain; degrees.
    static double stableHeight(double r, double thetaDeg, double thetaAorDeg)
    {
        const double psi = (thetaDeg - thetaAorDeg) * M_PI / 180.0;
        if (psi <= 0.0) return 0.0;
        if (psi >= M_PI / 4.0) return r;  // tan >= 1: clamped
        return std::min(r, r * std::tan(psi));
    }
};

} // namespace snow
