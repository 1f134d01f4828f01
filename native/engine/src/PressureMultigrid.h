// Internal: a geometric multigrid V-cycle for the wind's pressure Poisson problem, used to precondition
// its conjugate gradients (MGPCG, McAdams, Sifakis & Teran 2010). Jacobi-preconditioned CG needed
// ~75-110 iterations per projection on a 64^3 wind grid; with this, ~10.
#pragma once

#include <cstdint>
#include <vector>

namespace snow::_internal {

/// Cell kinds of the pressure problem.
enum class PressureCell : std::uint8_t {
    Fluid,  ///< an unknown
    Solid,  ///< a wall: no flow through its faces (Neumann)
    Open,   ///< the domain's edge: p = 0 (Dirichlet)
};

/// One symmetric V-cycle on a hierarchy of cell grids, each coarse cell standing for 2 x 2 x 2 fine
/// ones (Open if any child is, else Fluid if any child is). Red-black Gauss-Seidel smoothing, run in
/// the reverse colour order after the coarse correction, keeps the preconditioner symmetric, as CG
/// needs; it is deterministic on any number of threads. The fine grid's outermost cells must be Open.
class PressureMultigrid
{
public:
    /// @a cells holds n[0] * n[1] * n[2] kinds, x fastest.
    PressureMultigrid(const int n[3], std::vector<PressureCell> cells);

    /// z ~ A^-1 r for the 7-point Laplacian A on the fluid cells (unit spacing): dense arrays over the
    /// fine grid, zero off fluid cells. Not thread-safe (one scratch set).
    void apply(const std::vector<float>& r, std::vector<float>& z);

private:
    struct Level
    {
        int n[3];
        std::vector<PressureCell> cell;
        std::vector<float> diag;  ///< non-solid neighbours of each fluid cell
        std::vector<float> x, b, r;
        std::size_t index(int i, int j, int k) const { return (std::size_t(k) * n[1] + j) * n[0] + i; }
    };

    static void computeDiagonal(Level& level);
    static Level coarsen(const Level& fine);
    static void smooth(Level& level, int colour);
    static void residual(Level& level);
    void vcycle(std::size_t l);

    std::vector<Level> mLevels;
};

} // namespace snow::_internal
