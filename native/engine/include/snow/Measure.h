// Measurements of level sets: volume, area, trilinear sampling.
#pragma once

#include <openvdb/openvdb.h>

#include <cstddef>

namespace snow {

/// Enclosed volume of a level set (world units cubed), from OpenVDB's LevelSetMeasure.
double levelSetVolume(const openvdb::FloatGrid& grid);

/// Surface area of a level set (world units squared), from OpenVDB's LevelSetMeasure.
double levelSetArea(const openvdb::FloatGrid& grid);

/// Trilinear values of @a grid at @a count world-space points, in parallel; outside the narrow band the
/// background value (+/- half width) is returned.
void sampleWorld(const openvdb::FloatGrid& grid, const openvdb::Vec3d* points, std::size_t count,
                 float* values);

} // namespace snow
