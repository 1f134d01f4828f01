#include "snow/AngleOfRepose.h"

#include "snow/Error.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace snow {

double angleOfRepose(double t)
{
    if (!std::isfinite(t) || t < -35.0 || t > 0.0) {
        throw InvalidInput("temperature " + std::to_string(t) + " degC is outside the model's range "
                           "[-35, 0] degC; choose a temperature in that range");
    }
    // The PDF lost the exponent: 50 - 30 |T + 6|^-0.25 is the reading continuous at -8.5 (docs/model.md).
    if (t < -8.5) return 50.0 - 30.0 * std::pow(std::abs(t + 6.0), -0.25);
    return -(26.1418 / 8.5) * t;
}

double surfaceAngle(double normalZ)
{
    return std::asin(std::clamp(normalZ, -1.0, 1.0)) * 180.0 / M_PI;
}

} // namespace snow
