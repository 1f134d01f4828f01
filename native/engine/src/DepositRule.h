// Internal: DepositDomain's rules, the raise of phi_D a package makes where its trace came to rest and
// where the remainder it cannot hold goes on (the paper's section 4.5; Hold's departures from it are in
// the README's deposit-rule section).
#pragma once

#include "Deposit.h"
#include "Package.h"
#include "PackageTracer.h"

#include "snow/Buildup.h"

#include <openvdb/openvdb.h>

namespace snow::_internal {

/// FitVolume's widest domain, in package radii.
constexpr double kFitMaxDomain = 2.5;

/// What a rule reads while a frame runs: phi_D with the deposits applied so far (read only while a round
/// is planned), the settings, the tracer's context, and the smallest remainder still traced.
struct DepositRun
{
    openvdb::FloatGrid& surface;
    const BuildupSettings& settings;
    TraceContext context;
    double minVolume;
};

/// The raise of phi_D for package @a p at the stable site its trace found, under the settings' rule.
/// FitVolume and Hold may settle on another site (a wider domain, a draped layer): it replaces @a site,
/// whose lowest point is set to where Hold sends the remainder. Reads only, widening @a reads by every
/// voxel of phi_D it reads: a plan stays valid while no write touches that box, so deposits plan in
/// parallel.
DepositPlan planPackage(const DepositRun& run, const Package& p, DepositSite& site, openvdb::CoordBBox& reads);

/// Whether a deposit that adds @a added holds (almost) none of package @a p (kHoldStallShare).
bool isStall(double added, const Package& p);

} // namespace snow::_internal
