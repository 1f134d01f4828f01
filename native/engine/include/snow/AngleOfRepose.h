// Snow stability (paper section 4.1): the temperature-dependent angle of repose and the stability test.
#pragma once

namespace snow {

/// theta_AOR(T) in degrees for a temperature T in degrees C on [-35, 0] (after Fearing): cold powder
/// has a larger angle of repose, so warm snow sticks to steeper slopes. Throws InvalidInput outside.
double angleOfRepose(double temperatureC);

/// The angle in degrees between a unit normal with vertical component @a normalZ and the horizontal
/// plane: 90 on flat ground, 0 on a vertical wall, negative on an overhang.
double surfaceAngle(double normalZ);

/// A surface point is stable when its angle is at least the angle of repose.
inline bool isStable(double surfaceAngleDeg, double angleOfReposeDeg)
{
    return surfaceAngleDeg >= angleOfReposeDeg;
}

} // namespace snow
