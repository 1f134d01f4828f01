#include "snow/WindField.h"

#include "snow/Error.h"
#include "snow/Measure.h"
#include "snow/SettingsSchema.h"

#include "PressureMultigrid.h"

#include <openvdb/tools/Interpolation.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <string>

namespace snow {

namespace _internal {

/// What a projection needs of the cells: the unknowns (fluid cells), each cell's unknown (-1: none),
/// the Laplacian's diagonal and the multigrid preconditioner.
struct PressureSystem
{
    std::vector<std::size_t> unknown;
    std::vector<int> slot;
    std::vector<std::uint8_t> open;  ///< per cell, bit a: air passes the face to the +a neighbour
    std::vector<float> diag;
    PressureMultigrid multigrid;
};

} // namespace _internal

namespace {

using openvdb::Vec3d;

/// Sum over [0, n) that does not depend on the number of threads (fixed split points).
template<typename F>
double deterministicSum(std::size_t n, F&& term)
{
    return tbb::parallel_deterministic_reduce(
        tbb::blocked_range<std::size_t>(0, n, 4096), 0.0,
        [&](const tbb::blocked_range<std::size_t>& r, double acc) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) acc += term(i);
            return acc;
        },
        [](double a, double b) { return a + b; });
}

/// Call body(axis, i, j, k) for every face of a grid of n cells, in parallel over slices.
template<typename F>
void forEachFace(const int n[3], F&& body)
{
    for (int axis = 0; axis < 3; ++axis) {
        const int nx = n[0] + (axis == 0), ny = n[1] + (axis == 1), nz = n[2] + (axis == 2);
        tbb::parallel_for(0, nz, [&](int k) {
            for (int j = 0; j < ny; ++j)
                for (int i = 0; i < nx; ++i) body(axis, i, j, k);
        });
    }
}

template<typename F>
double parallelMax(std::size_t n, F&& term)
{
    return tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, n, 4096), 0.0,
        [&](const tbb::blocked_range<std::size_t>& r, double acc) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) acc = std::max(acc, term(i));
            return acc;
        },
        [](double a, double b) { return std::max(a, b); });  // max is order-independent: deterministic
}

} // namespace

openvdb::BBoxd WindField::sceneBounds(const openvdb::FloatGrid& solid)
{
    const openvdb::CoordBBox box = solid.evalActiveVoxelBoundingBox();
    return openvdb::BBoxd(solid.indexToWorld(box.min()), solid.indexToWorld(box.max()));
}

WindField::WindField(const openvdb::BBoxd& scene, const WindSettings& settings) : mSettings(settings)
{
    validateWindSettings(settings);
    const double a = settings.direction * M_PI / 180.0;
    mWind = Vec3d(std::cos(a), std::sin(a), 0.0) * settings.speed;
    const Vec3d extent = scene.extents();
    const double longest = std::max({extent[0], extent[1], extent[2], 1e-6});
    const Vec3d pad(settings.padding * longest);
    mOrigin = scene.min() - pad;
    const Vec3d size = extent + 2.0 * pad;
    mH = (longest + 2.0 * pad[0]) / settings.resolution;
    for (int axis = 0; axis < 3; ++axis) mN[axis] = std::max(3, int(std::ceil(size[axis] / mH)));
    mCell.assign(std::size_t(mN[0]) * mN[1] * mN[2], Cell::Fluid);
    for (int k = 0; k < mN[2]; ++k)
        for (int j = 0; j < mN[1]; ++j)
            for (int i = 0; i < mN[0]; ++i)
                if (i == 0 || j == 0 || k == 0 || i == mN[0] - 1 || j == mN[1] - 1 || k == mN[2] - 1)
                    mCell[cellIndex(i, j, k)] = Cell::Boundary;
    for (int axis = 0; axis < 3; ++axis) {
        const std::size_t n = std::size_t(mN[0] + (axis == 0)) * (mN[1] + (axis == 1)) * (mN[2] + (axis == 2));
        mFace[axis].assign(n, float(mWind[axis]));
        mClosed[axis].assign(n, 0);
    }
    mPressure.assign(mCell.size(), 0.0f);
    cellsChanged();
}

void WindField::closeFacesOfSolidCells()
{
    forEachFace(mN, [&](int axis, int i, int j, int k) {
        int lo[3] = {i, j, k};
        lo[axis] -= 1;
        const int ijk[3] = {i, j, k};
        if ((ijk[axis] < mN[axis] && cell(i, j, k) == Cell::Solid) ||
            (lo[axis] >= 0 && cell(lo[0], lo[1], lo[2]) == Cell::Solid)) {
            mClosed[axis][faceIndex(axis, i, j, k)] = 1;
        }
    });
}

void WindField::cellsChanged()
{
    std::vector<std::int64_t> thin(std::size_t(mN[2]) + 1, 0);  // per slice k: a sum independent of threads
    for (int axis = 0; axis < 3; ++axis) mBuried[axis].assign(mFace[axis].size(), 0);
    for (int axis = 0; axis < 3; ++axis) mFree[axis].assign(mFace[axis].size(), 0);
    forEachFace(mN, [&](int axis, int i, int j, int k) {
        const std::size_t f = faceIndex(axis, i, j, k);
        mBuried[axis][f] = insideSolid(axis, i, j, k);
        mFree[axis][f] = faceIsFree(axis, i, j, k);
        int lo[3] = {i, j, k};
        lo[axis] -= 1;
        const int ijk[3] = {i, j, k};
        if (mClosed[axis][f] && lo[axis] >= 0 && ijk[axis] < mN[axis] && cell(i, j, k) != Cell::Solid &&
            cell(lo[0], lo[1], lo[2]) != Cell::Solid) {
            ++thin[std::size_t(k)];  // one slice is one task: no race
        }
    });
    mThinFaces = 0;
    for (std::int64_t t : thin) mThinFaces += t;
    mSystem.reset();
}

const _internal::PressureSystem& WindField::pressureSystem()
{
    if (mSystem) return *mSystem;
    // Unknowns: the free fluid cells. Boundary cells hold p = 0 (open to the global wind), solid faces
    // carry no flow (their terms drop out: a Neumann condition).
    std::vector<std::size_t> unknown;
    std::vector<int> slot(mCell.size(), -1);
    for (int k = 1; k < mN[2] - 1; ++k)
        for (int j = 1; j < mN[1] - 1; ++j)
            for (int i = 1; i < mN[0] - 1; ++i)
                if (cell(i, j, k) == Cell::Fluid) {
                    slot[cellIndex(i, j, k)] = int(unknown.size());
                    unknown.push_back(cellIndex(i, j, k));
                }
    const std::ptrdiff_t stride[3] = {1, mN[0], std::ptrdiff_t(mN[0]) * mN[1]};
    std::vector<std::uint8_t> open(mCell.size(), 0);
    tbb::parallel_for(0, mN[2], [&](int k) {
        for (int j = 0; j < mN[1]; ++j)
            for (int i = 0; i < mN[0]; ++i) {
                const int ijk[3] = {i, j, k};
                std::uint8_t bits = 0;
                for (int axis = 0; axis < 3; ++axis) {
                    int hi[3] = {i, j, k};
                    hi[axis] += 1;
                    if (ijk[axis] + 1 < mN[axis] && !mClosed[axis][faceIndex(axis, hi[0], hi[1], hi[2])]) bits |= 1 << axis;
                }
                open[cellIndex(i, j, k)] = bits;
            }
    });
    std::vector<float> diag(unknown.size());
    tbb::parallel_for(std::size_t(0), unknown.size(), [&](std::size_t u) {
        const std::size_t c = unknown[u];
        int count = 0;
        for (int axis = 0; axis < 3; ++axis) {
            count += (open[c] >> axis) & 1;
            count += (open[std::size_t(std::ptrdiff_t(c) - stride[axis])] >> axis) & 1;
        }
        diag[u] = float(std::max(count, 1));  // a cell closed on all sides: decoupled, any diagonal
    });
    std::vector<_internal::PressureCell> kinds(mCell.size());
    for (std::size_t c = 0; c < mCell.size(); ++c) {
        kinds[c] = mCell[c] == Cell::Fluid ? _internal::PressureCell::Fluid
                 : mCell[c] == Cell::Solid ? _internal::PressureCell::Solid : _internal::PressureCell::Open;
    }
    _internal::PressureMultigrid multigrid(mN, std::move(kinds), open);
    mSystem = std::make_shared<const _internal::PressureSystem>(_internal::PressureSystem{
        std::move(unknown), std::move(slot), std::move(open), std::move(diag), std::move(multigrid)});
    return *mSystem;
}

WindField::Cell WindField::cell(int i, int j, int k) const { return mCell[cellIndex(i, j, k)]; }

bool WindField::classify(const openvdb::FloatGrid& surface)
{
    std::vector<Vec3d> centres;
    centres.reserve(mCell.size());
    for (int k = 0; k < mN[2]; ++k)
        for (int j = 0; j < mN[1]; ++j)
            for (int i = 0; i < mN[0]; ++i) centres.push_back(mOrigin + Vec3d(i + 0.5, j + 0.5, k + 0.5) * mH);
    std::vector<float> phi(centres.size());  // in cellIndex() order
    sampleWorld(surface, centres.data(), centres.size(), phi.data());
    std::vector<Cell> cells(mCell.size());
    tbb::parallel_for(std::size_t(0), cells.size(), [&](std::size_t c) {
        const int i = int(c % mN[0]), j = int((c / mN[0]) % mN[1]), k = int(c / (std::size_t(mN[0]) * mN[1]));
        const bool edge = i == 0 || j == 0 || k == 0 || i == mN[0] - 1 || j == mN[1] - 1 || k == mN[2] - 1;
        cells[c] = phi[c] < 0.0f ? Cell::Solid : (edge ? Cell::Boundary : Cell::Fluid);
    });

    // A face between two open cells is closed when phi_D < 0 somewhere on the segment joining their
    // centres. Along an axis the trilinear phi of a distance field changes by at most the distance
    // moved (each of its partial derivatives is a mean of voxel differences, each at most one voxel),
    // so a step of phi cannot jump over a solid: the march strides through empty space and only near
    // a surface slows to half a voxel, which no wall two voxels thick slips through. The clamped band
    // (|phi| = half width away from surfaces) understates the distance, which keeps the bound true.
    // Where the segment runs through a tile (no leaf: every voxel the half width, or minus it), the
    // march jumps to the tile's far end at once: a voxel next to a tile of +w holds at least w minus a
    // voxel diagonal, so no negative value is interpolated within it (for half widths of 2 and more).
    constexpr double kSafety = 0.9;  // margin for a field that re-initialization has not yet made exact
    const double voxel = surface.voxelSize()[0];
    const double minStep = 0.5 * voxel;
    using Tree = openvdb::FloatTree;
    constexpr int kLeafDepth = int(Tree::DEPTH) - 1;
    const int tileDim[kLeafDepth] = {int(Tree::RootNodeType::ChildNodeType::DIM),
                                     int(Tree::RootNodeType::ChildNodeType::ChildNodeType::DIM),
                                     int(Tree::LeafNodeType::DIM)};
    std::vector<std::uint8_t> closed[3];
    for (int axis = 0; axis < 3; ++axis) {
        closed[axis].assign(mFace[axis].size(), 0);
        const int nz = mN[2] + (axis == 2);
        tbb::parallel_for(tbb::blocked_range<int>(0, nz), [&](const tbb::blocked_range<int>& range) {
            openvdb::FloatGrid::ConstAccessor acc = surface.getConstAccessor();
            openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> sampler(
                acc, surface.transform());
            const int nx = mN[0] + (axis == 0), ny = mN[1] + (axis == 1);
            for (int k = range.begin(); k != range.end(); ++k)
                for (int j = 0; j < ny; ++j)
                    for (int i = 0; i < nx; ++i) {
                        const int ijk[3] = {i, j, k};
                        if (ijk[axis] == 0 || ijk[axis] == mN[axis]) continue;  // outer faces: never free
                        int lo[3] = {i, j, k};
                        lo[axis] -= 1;
                        const std::size_t a = cellIndex(lo[0], lo[1], lo[2]), b = cellIndex(i, j, k);
                        if (cells[a] == Cell::Solid || cells[b] == Cell::Solid) continue;  // closed below
                        if (cells[a] == Cell::Boundary && cells[b] == Cell::Boundary) continue;  // never free
                        Vec3d x = centres[a];
                        const double end = mH - kSafety * phi[b];
                        for (double t = kSafety * phi[a]; t < end;) {
                            x[axis] = centres[a][axis] + t;
                            const Vec3d index = surface.transform().worldToIndex(x);
                            const openvdb::Coord ijk = openvdb::Coord::floor(index);
                            const int depth = acc.getValueDepth(ijk);
                            if (depth < kLeafDepth) {  // in a tile (or the root's background: -1)
                                if (acc.getValue(ijk) < 0.0f) {
                                    closed[axis][faceIndex(axis, i, j, k)] = 1;
                                    break;
                                }
                                const int dim = tileDim[std::max(depth, 0)];
                                const int far = (ijk[axis] & ~(dim - 1)) + dim - 1;  // last voxel in the tile
                                const double jump = (far - index[axis]) * voxel;
                                if (jump > minStep) {
                                    t += jump;
                                    continue;
                                }
                            }
                            const double value = sampler.wsSample(x);
                            if (value < 0.0) {
                                closed[axis][faceIndex(axis, i, j, k)] = 1;
                                break;
                            }
                            t += std::max(kSafety * value, minStep);
                        }
                    }
        });
    }

    std::int64_t changes = 0;
    for (std::size_t c = 0; c < cells.size(); ++c) changes += cells[c] != mCell[c];
    mCell.swap(cells);
    for (int axis = 0; axis < 3; ++axis) mClosed[axis].swap(closed[axis]);
    closeFacesOfSolidCells();
    for (int axis = 0; axis < 3; ++axis) {
        for (std::size_t f = 0; f < closed[axis].size(); ++f) changes += mClosed[axis][f] != closed[axis][f];
    }
    if (changes > 0) cellsChanged();
    mUnsolvedChanges += changes;
    return changes > 0;
}

bool WindField::faceIsFree(int axis, int i, int j, int k) const
{
    const int ijk[3] = {i, j, k};
    if (ijk[axis] == 0 || ijk[axis] == mN[axis]) return false;  // on the domain's outer boundary
    if (mClosed[axis][faceIndex(axis, i, j, k)]) return false;   // a solid cell or a thin solid
    int lo[3] = {i, j, k};
    lo[axis] -= 1;
    return !(cell(lo[0], lo[1], lo[2]) == Cell::Boundary && cell(i, j, k) == Cell::Boundary);
}

void WindField::resetFixedFaces()
{
    forEachFace(mN, [&](int axis, int i, int j, int k) {
        const std::size_t f = faceIndex(axis, i, j, k);
        if (mFree[axis][f]) return;
        mFace[axis][f] = mClosed[axis][f] ? 0.0f : float(mWind[axis]);
    });
}

bool WindField::outsideDomain(const Vec3d& g) const
{
    for (int a = 0; a < 3; ++a) {
        if (g[a] < 0.0 || g[a] > mN[a]) return true;
    }
    return false;
}

double WindField::component(int axis, const Vec3d& p) const
{
    const Vec3d g = (p - mOrigin) / mH;
    return outsideDomain(g) ? mWind[axis] : interpolate(axis, g);
}

// Inlined into velocity() and the advection: each sample ends in a division, whose latency a call
// left exposed (Figure 12's first solve 0.88 -> 0.82 s inlined; the wind the same).
__attribute__((always_inline)) inline double WindField::interpolate(int axis, Vec3d g) const
{
    for (int a = 0; a < 3; ++a) {
        if (a != axis) g[a] -= 0.5;
    }
    const int n[3] = {mN[0] + (axis == 0), mN[1] + (axis == 1), mN[2] + (axis == 2)};
    int i0[3];
    double t[3];
    for (int a = 0; a < 3; ++a) {
        const double c = std::clamp(g[a], 0.0, double(n[a] - 1));
        i0[a] = std::min(int(c), n[a] - 2);
        t[a] = c - i0[a];
    }
    // Faces inside a solid (between two solid cells) carry nothing meaningful: leaving them out keeps
    // the air sliding along a wall (free slip) instead of slowing to zero a cell away from it. A face a
    // thin solid closes stays in: its zero is the wall's own no-through-flow.
    // The eight faces lie at fixed strides from the first, and each weight is the product of three
    // per-axis weights: the advection samples four times per face and per step (component() was 40%
    // of Figure 12's first solve), and the same products and sums in the same order give the same wind.
    const double w[3][2] = {{1 - t[0], t[0]}, {1 - t[1], t[1]}, {1 - t[2], t[2]}};
    const std::size_t strideY = std::size_t(n[0]), strideZ = std::size_t(n[0]) * std::size_t(n[1]);
    const std::size_t first = std::size_t(i0[2]) * strideZ + std::size_t(i0[1]) * strideY + std::size_t(i0[0]);
    const float* f = mFace[axis].data();
    const std::uint8_t* buried = mBuried[axis].data();
    double sum = 0.0, weights = 0.0;
#pragma GCC unroll 8
    for (int corner = 0; corner < 8; ++corner) {
        const int dx = corner & 1, dy = (corner >> 1) & 1, dz = (corner >> 2) & 1;
        const std::size_t index = first + std::size_t(dx) + dy * strideY + dz * strideZ;
        if (buried[index]) continue;
        const double weight = w[0][dx] * w[1][dy] * w[2][dz];
        sum += weight * f[index];
        weights += weight;
    }
    return weights > 1e-12 ? sum / weights : 0.0;
}

bool WindField::insideSolid(int axis, int i, int j, int k) const
{
    const int ijk[3] = {i, j, k};
    int lo[3] = {i, j, k};
    lo[axis] -= 1;
    const bool hiSolid = ijk[axis] >= mN[axis] || cell(i, j, k) == Cell::Solid;
    const bool loSolid = lo[axis] < 0 || cell(lo[0], lo[1], lo[2]) == Cell::Solid;
    return hiSolid && loSolid && (ijk[axis] < mN[axis] || lo[axis] >= 0);
}

Vec3d WindField::velocity(const Vec3d& p) const
{
    // The grid position once for the three components (the divisions were a good part of their time).
    const Vec3d g = (p - mOrigin) / mH;
    if (outsideDomain(g)) return mWind;
    return Vec3d(interpolate(0, g), interpolate(1, g), interpolate(2, g));
}

struct WindField::SolveScratch
{
    std::vector<float> next[3], before[3];  ///< advect()'s new faces; the faces before an iteration
    std::vector<double> b, x, r, z, p, q;   ///< project()'s conjugate gradients
    /// The preconditioner's dense vectors, zero off the unknowns of @a system, and its workspace.
    std::vector<float> denseR, denseZ;
    std::optional<_internal::PressureMultigrid::Workspace> work;
    const _internal::PressureSystem* system = nullptr;  ///< the one they are for
};

void WindField::advect(double dt, SolveScratch& scratch)
{
    std::vector<float>* next = scratch.next;
    for (int axis = 0; axis < 3; ++axis) next[axis] = mFace[axis];
    forEachFace(mN, [&](int axis, int i, int j, int k) {
        if (!mFree[axis][faceIndex(axis, i, j, k)]) return;
        Vec3d x = mOrigin + Vec3d(i + 0.5, j + 0.5, k + 0.5) * mH;
        x[axis] -= 0.5 * mH;
        const Vec3d back = x - velocity(x) * dt;  // semi-Lagrangian: where this air came from
        next[axis][faceIndex(axis, i, j, k)] = float(component(axis, back));
    });
    for (int axis = 0; axis < 3; ++axis) mFace[axis].swap(next[axis]);
}

double WindField::divergence(int i, int j, int k) const
{
    return double(mFace[0][faceIndex(0, i + 1, j, k)]) - mFace[0][faceIndex(0, i, j, k)] +
           double(mFace[1][faceIndex(1, i, j + 1, k)]) - mFace[1][faceIndex(1, i, j, k)] +
           double(mFace[2][faceIndex(2, i, j, k + 1)]) - mFace[2][faceIndex(2, i, j, k)];
}

int WindField::project(Accuracy accuracy, SolveScratch& scratch)
{
    // Solve A p = -div with A the 7-point Laplacian on the fluid cells, by conjugate gradients
    // preconditioned with a multigrid V-cycle.
    const _internal::PressureSystem& system = pressureSystem();
    const std::vector<std::size_t>& unknown = system.unknown;
    const std::vector<int>& slot = system.slot;
    const std::vector<float>& diag = system.diag;
    const std::vector<std::uint8_t>& open = system.open;
    const std::size_t n = unknown.size();
    if (n == 0) return 0;
    const std::ptrdiff_t stride[3] = {1, mN[0], std::ptrdiff_t(mN[0]) * mN[1]};
    for (auto* v : {&scratch.b, &scratch.x, &scratch.r, &scratch.z, &scratch.p, &scratch.q}) v->resize(n);
    std::vector<double> &b = scratch.b, &x = scratch.x, &r = scratch.r, &z = scratch.z, &p = scratch.p, &q = scratch.q;
    tbb::parallel_for(std::size_t(0), n, [&](std::size_t u) {
        const std::size_t c = unknown[u];
        const int i = int(c % mN[0]), j = int((c / mN[0]) % mN[1]), k = int(c / (std::size_t(mN[0]) * mN[1]));
        b[u] = -divergence(i, j, k);
        x[u] = mPressure[c];
    });
    auto apply = [&](const std::vector<double>& v, std::vector<double>& out) {
        tbb::parallel_for(std::size_t(0), n, [&](std::size_t u) {
            const std::size_t c = unknown[u];
            double s = diag[u] * v[u];
            for (int axis = 0; axis < 3; ++axis)
                for (int d : {-1, 1}) {
                    const std::size_t other = std::size_t(std::ptrdiff_t(c) + d * stride[axis]);
                    if (!((open[d < 0 ? other : c] >> axis) & 1)) continue;  // closed: no coupling
                    const int nb = slot[other];
                    if (nb >= 0) s -= v[std::size_t(nb)];
                }
            out[u] = s;
        });
    };
    // The preconditioner: one multigrid V-cycle over the whole cell grid (unknowns scattered into it).
    if (scratch.system != &system) {  // the cells do not change during a solve: once
        scratch.work = system.multigrid.workspace();
        scratch.denseR.assign(mCell.size(), 0.0f);
        scratch.system = &system;
    }
    _internal::PressureMultigrid::Workspace& work = *scratch.work;
    std::vector<float> &denseR = scratch.denseR, &denseZ = scratch.denseZ;
    auto precondition = [&]() {
        tbb::parallel_for(std::size_t(0), n, [&](std::size_t u) { denseR[unknown[u]] = float(r[u]); });
        system.multigrid.apply(denseR, denseZ, work);
        tbb::parallel_for(std::size_t(0), n, [&](std::size_t u) { z[u] = denseZ[unknown[u]]; });
    };

    apply(x, q);
    tbb::parallel_for(std::size_t(0), n, [&](std::size_t u) { r[u] = b[u] - q[u]; });
    precondition();
    tbb::parallel_for(std::size_t(0), n, [&](std::size_t u) { p[u] = z[u]; });
    // Targets on the residual (= the divergence left, in face-velocity units summed per cell).
    const double exact = 1e-6 * mSettings.speed * std::sqrt(double(n));
    double rr = deterministicSum(n, [&](std::size_t u) { return r[u] * r[u]; });
    const double target = accuracy == Accuracy::Exact ? exact : std::max(exact, 1e-3 * std::sqrt(rr));
    double rz = deterministicSum(n, [&](std::size_t u) { return r[u] * z[u]; });
    int it = 0;
    while (std::sqrt(rr) > target && it < 1000) {
        if (it % 8 == 0) throwIfCanceled(mInterrupter);
        ++it;
        apply(p, q);
        const double alpha = rz / deterministicSum(n, [&](std::size_t u) { return p[u] * q[u]; });
        rr = deterministicSum(n, [&](std::size_t u) {
            x[u] += alpha * p[u];
            r[u] -= alpha * q[u];
            return r[u] * r[u];
        });
        if (std::sqrt(rr) <= target) break;
        precondition();
        const double rzNext = deterministicSum(n, [&](std::size_t u) { return r[u] * z[u]; });
        const double beta = rzNext / rz;
        rz = rzNext;
        tbb::parallel_for(std::size_t(0), n, [&](std::size_t u) { p[u] = z[u] + beta * p[u]; });
    }
    std::fill(mPressure.begin(), mPressure.end(), 0.0f);
    for (std::size_t u = 0; u < n; ++u) mPressure[unknown[u]] = float(x[u]);

    // u -= grad p on every free face (boundary and solid cells read p = 0; solid faces are not free).
    forEachFace(mN, [&](int axis, int i, int j, int k) {
        if (!mFree[axis][faceIndex(axis, i, j, k)]) return;
        int lo[3] = {i, j, k};
        lo[axis] -= 1;
        const double gradient = double(mPressure[cellIndex(i, j, k)]) - mPressure[cellIndex(lo[0], lo[1], lo[2])];
        mFace[axis][faceIndex(axis, i, j, k)] -= float(gradient);
    });
    return it;
}

double WindField::maxClosedFaceFlux() const
{
    double worst = 0.0;
    for (int axis = 0; axis < 3; ++axis) {
        for (std::size_t f = 0; f < mFace[axis].size(); ++f) {
            if (mClosed[axis][f]) worst = std::max(worst, std::abs(double(mFace[axis][f])));
        }
    }
    return worst;
}

double WindField::maxDivergence() const
{
    if (mSettings.speed <= 0.0) return 0.0;
    return parallelMax(mCell.size(), [&](std::size_t c) {
        if (mCell[c] != Cell::Fluid) return 0.0;
        const int i = int(c % mN[0]), j = int((c / mN[0]) % mN[1]), k = int(c / (std::size_t(mN[0]) * mN[1]));
        return std::abs(divergence(i, j, k));
    }) / mSettings.speed;
}

WindSolveStats WindField::solve(Interrupter* interrupter)
{
    const auto start = std::chrono::steady_clock::now();
    WindSolveStats stats;
    struct Polled {  // project() polls the interrupter of the solve running, and only of that one
        Interrupter*& slot;
        ~Polled() { slot = nullptr; }
    } polled{mInterrupter = interrupter};
    resetFixedFaces();
    SolveScratch scratch;
    if (mSettings.speed > 0.0) {
        stats.pressureIterations += project(Accuracy::Rough, scratch);  // first: potential flow around the solids
        const int iterations = mSolved ? mSettings.maxResolveIterations : mSettings.maxIterations;
        for (int it = 0; it < iterations; ++it) {
            throwIfCanceled(interrupter);
            const std::vector<float>* before = scratch.before;
            for (int axis = 0; axis < 3; ++axis) scratch.before[axis] = mFace[axis];
            double fastest = mSettings.speed;
            for (int axis = 0; axis < 3; ++axis) {
                fastest = std::max(fastest, parallelMax(mFace[axis].size(),
                    [&](std::size_t f) { return std::abs(double(mFace[axis][f])); }));
            }
            advect(mH / fastest, scratch);  // one cell per step at the fastest speed
            resetFixedFaces();
            stats.pressureIterations += project(Accuracy::Rough, scratch);
            double change = 0.0;
            for (int axis = 0; axis < 3; ++axis) {
                change = std::max(change, parallelMax(mFace[axis].size(), [&](std::size_t f) {
                    return std::abs(double(mFace[axis][f]) - before[axis][f]);
                }));
            }
            stats.iterations = it + 1;
            stats.change = change / mSettings.speed;
            if (stats.change < mSettings.tolerance) {
                stats.converged = true;
                break;
            }
        }
        stats.pressureIterations += project(Accuracy::Exact, scratch);
    } else {
        stats.converged = true;
    }
    mSolved = true;
    mUnsolvedChanges = 0;
    stats.maxDivergence = maxDivergence();
    stats.solidCells = std::count(mCell.begin(), mCell.end(), Cell::Solid);
    stats.thinFaces = mThinFaces;
    stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return stats;
}

openvdb::GridPtrVec WindField::exportState() const
{
    openvdb::GridPtrVec grids;
    auto dense = [&](const char* name, int nx, int ny, int nz, auto&& value) {
        auto grid = openvdb::FloatGrid::create(0.0f);
        grid->setName(name);
        auto xform = openvdb::math::Transform::createLinearTransform(mH);
        xform->postTranslate(mOrigin);
        grid->setTransform(xform);
        auto acc = grid->getAccessor();
        for (int k = 0; k < nz; ++k)
            for (int j = 0; j < ny; ++j)
                for (int i = 0; i < nx; ++i) acc.setValueOn(openvdb::Coord(i, j, k), value(i, j, k));
        grids.push_back(grid);
    };
    for (int axis = 0; axis < 3; ++axis) {
        dense(kStateNames[axis], mN[0] + (axis == 0), mN[1] + (axis == 1), mN[2] + (axis == 2),
              [&](int i, int j, int k) { return mFace[axis][faceIndex(axis, i, j, k)]; });
    }
    dense(kStateNames[3], mN[0], mN[1], mN[2], [&](int i, int j, int k) { return mPressure[cellIndex(i, j, k)]; });
    dense(kStateNames[4], mN[0], mN[1], mN[2],
          [&](int i, int j, int k) { return cell(i, j, k) == Cell::Solid ? 1.0f : 0.0f; });
    // Bit a: the cell's -a face is closed (the outer +a faces follow from the cells).
    dense(kStateNames[5], mN[0], mN[1], mN[2], [&](int i, int j, int k) {
        int bits = 0;
        for (int axis = 0; axis < 3; ++axis) bits |= int(mClosed[axis][faceIndex(axis, i, j, k)]) << axis;
        return float(bits);
    });
    // So that a resumed run re-solves in the same frames as an uninterrupted one.
    grids.front()->insertMeta(kUnsolvedChangesMeta, openvdb::Int64Metadata(mUnsolvedChanges));
    return grids;
}

void WindField::importState(const openvdb::GridPtrVec& grids)
{
    auto find = [&](const char* name) -> openvdb::FloatGrid::ConstPtr {
        for (const auto& g : grids) {
            if (g && g->getName() == name) return openvdb::gridConstPtrCast<openvdb::FloatGrid>(g);
        }
        throw InvalidInput(std::string("the saved wind state has no grid '") + name + "'; re-bake from the start");
    };
    auto load = [&](const char* name, int nx, int ny, int nz, auto&& store) {
        const auto grid = find(name);
        const openvdb::CoordBBox box = grid->evalActiveVoxelBoundingBox();
        if (box.min() != openvdb::Coord(0) || box.max() != openvdb::Coord(nx - 1, ny - 1, nz - 1)) {
            throw InvalidInput(std::string("the saved wind grid '") + name + "' does not fit this wind "
                               "domain (settings changed?); re-bake from the start");
        }
        auto acc = grid->getConstAccessor();
        for (int k = 0; k < nz; ++k)
            for (int j = 0; j < ny; ++j)
                for (int i = 0; i < nx; ++i) store(i, j, k, acc.getValue(openvdb::Coord(i, j, k)));
    };
    for (int axis = 0; axis < 3; ++axis) {
        load(kStateNames[axis], mN[0] + (axis == 0), mN[1] + (axis == 1), mN[2] + (axis == 2),
             [&](int i, int j, int k, float v) { mFace[axis][faceIndex(axis, i, j, k)] = v; });
    }
    load(kStateNames[3], mN[0], mN[1], mN[2], [&](int i, int j, int k, float v) { mPressure[cellIndex(i, j, k)] = v; });
    load(kStateNames[4], mN[0], mN[1], mN[2], [&](int i, int j, int k, float v) {
        const bool edge = i == 0 || j == 0 || k == 0 || i == mN[0] - 1 || j == mN[1] - 1 || k == mN[2] - 1;
        mCell[cellIndex(i, j, k)] = v > 0.5f ? Cell::Solid : (edge ? Cell::Boundary : Cell::Fluid);
    });
    for (int axis = 0; axis < 3; ++axis) std::fill(mClosed[axis].begin(), mClosed[axis].end(), 0);
    // A state saved before faces were classified has no closed faces: its thin solids come back at the
    // next classify(), and the field counts as unsolved (share 1) so that it re-solves then.
    const bool hasClosed = std::any_of(grids.begin(), grids.end(),
                                       [](const openvdb::GridBase::Ptr& g) { return g && g->getName() == kStateNames[5]; });
    if (hasClosed) {
        load(kStateNames[5], mN[0], mN[1], mN[2], [&](int i, int j, int k, float v) {
            const int bits = int(std::lround(v));
            for (int axis = 0; axis < 3; ++axis) mClosed[axis][faceIndex(axis, i, j, k)] = (bits >> axis) & 1;
        });
    }
    closeFacesOfSolidCells();
    cellsChanged();
    mSolved = true;
    const auto saved = find(kStateNames[0])->getMetadata<openvdb::Int64Metadata>(kUnsolvedChangesMeta);
    mUnsolvedChanges = !hasClosed ? std::int64_t(mCell.size()) : saved ? std::max<std::int64_t>(saved->value(), 0) : 0;
}

} // namespace snow
