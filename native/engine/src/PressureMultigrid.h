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
/// ones (Open if any child is, else Fluid if any child is). Each face carries a conductance: 1 or 0 on
/// the fine grid (0 where a solid closes it, also one thinner than a cell), and on a coarse grid the
/// mean of the four fine faces it covers, so a thin wall the fine grid sees is not lost when coarsening. Red-black Gauss-Seidel smoothing, run in
/// the reverse colour order after the coarse correction, keeps the preconditioner symmetric, as CG
/// needs; it is deterministic on any number of threads. The fine grid's outermost cells must be Open.
class PressureMultigrid
{
public:
    /// Per-level vectors one V-cycle works in; one per solve, so the hierarchy itself stays read-only
    /// (and shared by copies of a wind field).
    struct Workspace
    {
        struct Vectors { std::vector<float> x, b, r; };
        std::vector<Vectors> levels;
    };

    /// @a cells holds n[0] * n[1] * n[2] kinds, x fastest; bit a of @a open[c] says whether air can
    /// pass the face between cell c and its +a neighbour (0 on faces of solid cells and faces a solid
    /// between the two cell centres closes).
    PressureMultigrid(const int n[3], std::vector<PressureCell> cells, const std::vector<std::uint8_t>& open);

    /// Zeroed vectors for apply().
    Workspace workspace() const;

    /// z ~ A^-1 r for the 7-point Laplacian A on the fluid cells (unit spacing): dense arrays over the
    /// fine grid, zero off fluid cells.
    void apply(const std::vector<float>& r, std::vector<float>& z, Workspace& work) const;

private:
    struct Level
    {
        int n[3];
        std::vector<PressureCell> cell;
        std::vector<float> weight[3];  ///< conductance of the face between a cell and its +axis neighbour
        std::vector<float> diag;       ///< sum of a fluid cell's six conductances
        std::size_t index(int i, int j, int k) const { return (std::size_t(k) * n[1] + j) * n[0] + i; }
    };
    using Vectors = Workspace::Vectors;

    static void computeDiagonal(Level& level);
    static Level coarsen(const Level& fine);
    static void smooth(const Level& level, Vectors& v, int colour);
    static void residual(const Level& level, Vectors& v);
    void vcycle(std::size_t l, Workspace& work) const;

    std::vector<Level> mLevels;
};

} // namespace snow::_internal
