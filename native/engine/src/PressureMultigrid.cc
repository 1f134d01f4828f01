#include "PressureMultigrid.h"

#include <tbb/parallel_for.h>

#include <algorithm>

namespace snow::_internal {

namespace {

constexpr int kSmoothingSweeps = 2;  // red-black pairs before and after the coarse correction
constexpr int kCoarsestSweeps = 16;
constexpr int kCoarsestCells = 4;    // stop coarsening at this many cells along the shortest axis

/// The six neighbours' offsets of a cell in a level of @a n cells, in the order -x, +x, -y, +y, -z, +z.
struct Strides
{
    std::ptrdiff_t d[6];
    explicit Strides(const int n[3])
    {
        const std::ptrdiff_t sy = n[0], sz = std::ptrdiff_t(n[0]) * n[1];
        const std::ptrdiff_t values[6] = {-1, 1, -sy, sy, -sz, sz};
        std::copy(values, values + 6, d);
    }
};

/// The conductance of face @a f (in Strides order) of cell @a c: a face is stored once, on its low cell.
inline float conductance(const std::vector<float> (&weight)[3], const Strides& s, std::size_t c, int f)
{
    return weight[f / 2][f & 1 ? c : std::size_t(std::ptrdiff_t(c) + s.d[f])];
}

} // namespace

PressureMultigrid::PressureMultigrid(const int n[3], std::vector<PressureCell> cells,
                                     const std::vector<std::uint8_t>& open)
{
    Level fine;
    std::copy(n, n + 3, fine.n);
    fine.cell = std::move(cells);
    for (int a = 0; a < 3; ++a) {
        fine.weight[a].resize(fine.cell.size());
        for (std::size_t c = 0; c < open.size(); ++c) fine.weight[a][c] = (open[c] >> a) & 1 ? 1.0f : 0.0f;
    }
    computeDiagonal(fine);
    mLevels.push_back(std::move(fine));
    while (std::min({mLevels.back().n[0], mLevels.back().n[1], mLevels.back().n[2]}) > kCoarsestCells) {
        Level coarse = coarsen(mLevels.back());
        if (std::none_of(coarse.cell.begin(), coarse.cell.end(), [](PressureCell c) { return c == PressureCell::Fluid; })) break;
        mLevels.push_back(std::move(coarse));
    }
}

void PressureMultigrid::computeDiagonal(Level& level)
{
    const std::size_t size = level.cell.size();
    level.diag.assign(size, 0.0f);
    const Strides s(level.n);
    for (std::size_t c = 0; c < size; ++c) {
        if (level.cell[c] != PressureCell::Fluid) continue;  // fluid cells never lie on the outer layer
        float sum = 0.0f;
        for (int f = 0; f < 6; ++f) {
            if (level.cell[std::size_t(std::ptrdiff_t(c) + s.d[f])] != PressureCell::Solid) sum += conductance(level.weight, s, c, f);
        }
        level.diag[c] = sum > 0.0f ? sum : 1.0f;  // a cell walled in on all sides: decoupled, any diagonal
    }
}

PressureMultigrid::Level PressureMultigrid::coarsen(const Level& fine)
{
    Level coarse;
    for (int a = 0; a < 3; ++a) coarse.n[a] = (fine.n[a] + 1) / 2;
    coarse.cell.assign(std::size_t(coarse.n[0]) * coarse.n[1] * coarse.n[2], PressureCell::Solid);
    for (int k = 0; k < coarse.n[2]; ++k)
        for (int j = 0; j < coarse.n[1]; ++j)
            for (int i = 0; i < coarse.n[0]; ++i) {
                bool open = false, fluid = false;
                for (int c = 0; c < 8; ++c) {
                    const int fi = 2 * i + (c & 1), fj = 2 * j + ((c >> 1) & 1), fk = 2 * k + ((c >> 2) & 1);
                    if (fi >= fine.n[0] || fj >= fine.n[1] || fk >= fine.n[2]) continue;
                    const PressureCell kind = fine.cell[fine.index(fi, fj, fk)];
                    open |= kind == PressureCell::Open;
                    fluid |= kind == PressureCell::Fluid;
                }
                // The coarse grid's outer layer covers the fine one's, which is Open: it stays Open.
                const bool edge = i == 0 || j == 0 || k == 0 || i == coarse.n[0] - 1 || j == coarse.n[1] - 1 ||
                                  k == coarse.n[2] - 1;
                coarse.cell[coarse.index(i, j, k)] =
                    open || edge ? PressureCell::Open : (fluid ? PressureCell::Fluid : PressureCell::Solid);
            }
    // A coarse face covers the 2 x 2 fine faces between the children that touch it; its conductance
    // is their mean (1 when all are open, as the unit stencil had before faces carried one).
    for (int a = 0; a < 3; ++a) {
        coarse.weight[a].assign(coarse.cell.size(), 0.0f);
        const int b = (a + 1) % 3, c = (a + 2) % 3;
        for (int k = 0; k < coarse.n[2]; ++k)
            for (int j = 0; j < coarse.n[1]; ++j)
                for (int i = 0; i < coarse.n[0]; ++i) {
                    int f[3] = {2 * i, 2 * j, 2 * k};
                    f[a] += 1;  // the children on the +a side of this coarse cell
                    if (f[a] + 1 >= fine.n[a]) continue;
                    float sum = 0.0f;
                    for (int t = 0; t < 4; ++t) {
                        int g[3] = {f[0], f[1], f[2]};
                        g[b] += t & 1;
                        g[c] += t >> 1;
                        if (g[b] < fine.n[b] && g[c] < fine.n[c]) sum += fine.weight[a][fine.index(g[0], g[1], g[2])];
                    }
                    coarse.weight[a][coarse.index(i, j, k)] = 0.25f * sum;
                }
    }
    computeDiagonal(coarse);
    return coarse;
}

void PressureMultigrid::smooth(const Level& level, Vectors& v, int colour)
{
    const Strides s(level.n);
    tbb::parallel_for(1, level.n[2] - 1, [&](int k) {
        for (int j = 1; j < level.n[1] - 1; ++j) {
            for (int i = 1 + ((1 + j + k + colour) & 1); i < level.n[0] - 1; i += 2) {
                const std::size_t c = level.index(i, j, k);
                if (level.cell[c] != PressureCell::Fluid) continue;
                float sum = v.b[c];
                for (int f = 0; f < 6; ++f) {
                    const std::size_t nb = std::size_t(std::ptrdiff_t(c) + s.d[f]);
                    if (level.cell[nb] == PressureCell::Fluid) sum += conductance(level.weight, s, c, f) * v.x[nb];
                }
                v.x[c] = sum / level.diag[c];
            }
        }
    });
}

void PressureMultigrid::residual(const Level& level, Vectors& v)
{
    const Strides s(level.n);
    tbb::parallel_for(std::size_t(0), level.cell.size(), [&](std::size_t c) {
        if (level.cell[c] != PressureCell::Fluid) {
            v.r[c] = 0.0f;
            return;
        }
        float ax = level.diag[c] * v.x[c];
        for (int f = 0; f < 6; ++f) {
            const std::size_t nb = std::size_t(std::ptrdiff_t(c) + s.d[f]);
            if (level.cell[nb] == PressureCell::Fluid) ax -= conductance(level.weight, s, c, f) * v.x[nb];
        }
        v.r[c] = v.b[c] - ax;
    });
}

void PressureMultigrid::vcycle(std::size_t l, Workspace& work) const
{
    const Level& level = mLevels[l];
    Vectors& v = work.levels[l];
    std::fill(v.x.begin(), v.x.end(), 0.0f);
    if (l + 1 == mLevels.size()) {
        for (int sweep = 0; sweep < kCoarsestSweeps; ++sweep) {  // red-black then black-red: symmetric
            smooth(level, v, 0); smooth(level, v, 1); smooth(level, v, 1); smooth(level, v, 0);
        }
        return;
    }
    for (int sweep = 0; sweep < kSmoothingSweeps; ++sweep) { smooth(level, v, 0); smooth(level, v, 1); }
    residual(level, v);
    const Level& coarse = mLevels[l + 1];
    Vectors& cv = work.levels[l + 1];
    // Restriction: the coarse right-hand side is the children's residual sum / 2 (the mean, times the
    // (2h)^2 / h^2 = 4 of the unscaled coarse stencil); a multiple of the prolongation's transpose.
    tbb::parallel_for(0, coarse.n[2], [&](int k) {
        for (int j = 0; j < coarse.n[1]; ++j)
            for (int i = 0; i < coarse.n[0]; ++i) {
                const std::size_t cc = coarse.index(i, j, k);
                if (coarse.cell[cc] != PressureCell::Fluid) { cv.b[cc] = 0.0f; continue; }
                float sum = 0.0f;
                for (int c = 0; c < 8; ++c) {
                    const int fi = 2 * i + (c & 1), fj = 2 * j + ((c >> 1) & 1), fk = 2 * k + ((c >> 2) & 1);
                    if (fi < level.n[0] && fj < level.n[1] && fk < level.n[2]) sum += v.r[level.index(fi, fj, fk)];
                }
                cv.b[cc] = 0.5f * sum;
            }
    });
    vcycle(l + 1, work);
    // Prolongation: each fine fluid cell takes its parent's correction (piecewise constant).
    tbb::parallel_for(0, level.n[2], [&](int k) {
        for (int j = 0; j < level.n[1]; ++j)
            for (int i = 0; i < level.n[0]; ++i) {
                const std::size_t c = level.index(i, j, k);
                if (level.cell[c] == PressureCell::Fluid) v.x[c] += cv.x[coarse.index(i / 2, j / 2, k / 2)];
            }
    });
    for (int sweep = 0; sweep < kSmoothingSweeps; ++sweep) { smooth(level, v, 1); smooth(level, v, 0); }
}

PressureMultigrid::Workspace PressureMultigrid::workspace() const
{
    Workspace work;
    for (const Level& level : mLevels) {
        const std::size_t size = level.cell.size();
        work.levels.push_back({std::vector<float>(size, 0.0f), std::vector<float>(size, 0.0f),
                               std::vector<float>(size, 0.0f)});
    }
    return work;
}

void PressureMultigrid::apply(const std::vector<float>& r, std::vector<float>& z, Workspace& work) const
{
    Vectors& fine = work.levels.front();
    std::copy(r.begin(), r.end(), fine.b.begin());
    vcycle(0, work);
    z = fine.x;
}

} // namespace snow::_internal
