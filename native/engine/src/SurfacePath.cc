#include "SurfacePath.h"

#include <algorithm>
#include <cmath>

namespace snow::_internal {

using openvdb::Vec3d;

PathAudit::PathAudit(const openvdb::FloatGrid* solid, double dx) : mDx(dx)
{
    if (solid) mSolid.emplace(*solid);
}

void PathAudit::operator()(const Vec3d& from, const Vec3d& to)
{
    if (mSolid && !segmentIsFree(*mSolid, from, to, mDx)) ++mCrossings;
}

bool segmentIsFree(SurfaceProbe& probe, const Vec3d& a, const Vec3d& b, double dx)
{
    const double floor = -kFreePathDepth * dx;
    const int n = std::max(1, int(std::ceil((b - a).length() / (0.25 * dx))));
    for (int i = 0; i <= n; ++i) {
        if (probe.value(a + (b - a) * (double(i) / n)) < floor) return false;
    }
    return true;
}

Vec3d marchToSurface(SurfaceProbe& probe, Vec3d point, const Vec3d& direction, SurfaceProbe& solid, double dx)
{
    for (int i = 0; i < 64; ++i) {
        const double phi = probe.value(point);
        if (phi >= 0.0) break;
        const Vec3d next = point + direction * (-phi + 1e-6);
        if (!segmentIsFree(solid, point, next, dx)) break;
        point = next;
    }
    return point;
}

double freeDistance(SurfaceProbe& probe, const Vec3d& from, const Vec3d& direction, double distance, double dx)
{
    const double floor = -kFreePathDepth * dx, step = 0.25 * dx;
    double travelled = 0.0;
    while (travelled < distance) {
        const double next = std::min(distance, travelled + step);
        if (probe.value(from + direction * next) < floor) break;
        travelled = next;
    }
    return travelled;
}

bool stepOnSurface(SurfaceProbe& probe, Vec3d& from, Vec3d& normal, const Vec3d& step, double dx)
{
    Vec3d to = from + step, n;
    if (!probe.closestPoint(to, n)) return false;
    if (!segmentIsFree(probe, from, to, dx)) return false;
    from = to;
    normal = n;
    return true;
}

double walkOnSurface(SurfaceProbe& probe, Vec3d& from, Vec3d& normal, Vec3d heading, double distance, double dx,
                     PathAudit& audit)
{
    double walked = 0.0;
    while (walked < distance) {
        heading -= normal * heading.dot(normal);  // stay in the tangent plane
        const double len = heading.length();
        if (len < 1e-6 || normal.z() < 0.0) break;
        heading /= len;
        const double step = std::min(dx, distance - walked);
        const Vec3d before = from;
        if (!stepOnSurface(probe, from, normal, heading * step, dx)) break;
        audit(before, from);
        walked += step;
    }
    return walked;
}

} // namespace snow::_internal
