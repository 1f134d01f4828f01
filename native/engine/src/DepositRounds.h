// Internal: which deposits of a batch are planned side by side in one round (Buildup.cc's applyBatch):
// where each is expected to read and write phi_D, and how many may go together. Only a schedule: the
// snow never depends on it, since a plan is kept only if nothing it read was written after the state it
// read (planPackage's record).
#pragma once

#include "DepositRule.h"

#include <openvdb/openvdb.h>

#include <cstddef>
#include <cstdint>

namespace snow::_internal {

/// Deposits planned side by side per thread, at most. A wider round goes on further before a plan reads
/// what an earlier one wrote: on 2 threads, 25 frames, 2 / 4 / 8 side by side took Figure 9's deposits
/// 2.51 / 2.37 / 2.31 s and Figure 12's 1.30 / 1.14 / 1.07 s; Figure 10's (layers, each parallel within)
/// 25.2 / 25.3 / 25.1 s; one at a time, Figure 9's took 2.96 s. Later, with the deposits faster, 8
/// against 4 side by side (whole processes, 5 pairs): the slab scene 1.01x, Figure 9 0.99x, Figure 12
/// 1.00x the time, the snow the same: no gain, so 4, the fewer plans and layers held at once.
constexpr std::size_t kSpeculationPerThread = 4;

/// A deposit whose largest plan (under Hold, a draped layer) reads a box of more voxels than this is
/// planned alone: plans side by side each hold their own layer's lists and scratch. Planned beside
/// others, the 2-frame peaks of the bunny at 256^3 (layers of 8.0 million voxels) and 512^3 (50 million)
/// rose from 274 to 333 MB and from 572-580 to 609-681 MB; with this bound 281-282 and 572-579. The
/// paper scenes' layers read 1.7 (Figure 10) and 4.6 million voxels (Figure 11).
constexpr std::uint64_t kSpeculativeRegionVoxels = std::uint64_t(6) << 20;

/// Where more than this share of the deposits drape layers, every deposit is expected to reach as far
/// as a layer (expectedRegion): on the Figure 10 bunny (64% layers) deposits expected to stay within
/// their shape's sphere drape layers that reach the others of their round, and 68-91 plans in 25 frames
/// were made in vain (1.02x the time of the waves, 1.04x the CPU); 3 with this. Figure 9 drapes 17%,
/// Figure 12 11%.
constexpr double kLayersLikelyShare = 0.3;

/// Where the deposit of package @a p at @a site is expected to read and write phi_D: its shape's sphere
/// round the traced centre with the band round it, or what a layer reads for the remainder of a draped
/// layer (in a chain of them, nearly always another) and for any package where @a layersLikely. Only a
/// guess, to choose which deposits to plan side by side (FitVolume widens its domain, a stall drapes a
/// layer); what decides whether a plan is kept is what it really read.
openvdb::CoordBBox expectedRegion(const DepositRun& run, const Package& p, const DepositSite& site, bool layersLikely);

/// Whether the deposit of package @a p at @a site may be planned beside others: not where the largest
/// plan it can make (a draped layer, under Hold) spans more than kSpeculativeRegionVoxels.
bool mayPlanBesideOthers(const DepositRun& run, const Package& p, const DepositSite& site);

/// How many deposits are planned side by side at most: none beside another on one thread, where a plan
/// made in vain is only lost time.
std::size_t speculationWidth();

} // namespace snow::_internal
