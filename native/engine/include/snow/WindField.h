// Wind (paper section 4): a Stable-Fluids velocity field (Stam 1999) on a staggered grid over a domain
// that contains the scene, with solid cells where phi_D < 0 and closed faces wherever a solid lies between
// two cell centres (so a wall or ground thinner than a cell still stops the air), solved to a steady
// state and re-solved, warm-started, when snow changes which cells are solid or which faces are closed.
#pragma once

#include "snow/Interrupter.h"

#include <openvdb/openvdb.h>

#include <cstdint>
#include <memory>
#include <vector>

namespace snow {

namespace _internal { struct PressureSystem; }

/// Settings of the wind solve.
struct WindSettings
{
    double speed = 0.0;          ///< global wind speed (m/s); 0 = still air, no solve
    double direction = 0.0;      ///< azimuth the wind blows towards, degrees counter-clockwise from +X
    int resolution = 64;         ///< cells along the domain's longest axis
    double padding = 0.25;       ///< domain margin around the scene, as a fraction of its longest side
    double tolerance = 0.01;     ///< steady state: max velocity change per iteration / speed
    int maxIterations = 30;      ///< advection-projection iterations of the first solve
    int maxResolveIterations = 4;  ///< of a warm-started re-solve (a wake behind a building never settles;
                                   ///< the change per iteration stays ~0.04 after 4 or 8)
};

/// What a solve did.
struct WindSolveStats
{
    int iterations = 0;          ///< advection-projection iterations
    int pressureIterations = 0;  ///< conjugate-gradient iterations, summed
    double change = 0.0;         ///< last max velocity change / speed (the steady-state residual)
    double maxDivergence = 0.0;  ///< max |div u| h / speed over fluid cells after the last projection
    bool converged = false;
    double seconds = 0.0;
    std::int64_t solidCells = 0;
    std::int64_t thinFaces = 0;  ///< closed faces between two non-solid cells: solids thinner than a cell
};

/// The velocity field. Cells on the domain's boundary carry the global wind; outside the domain the
/// global wind is used; solid faces carry none.
class WindField
{
public:
    /// A domain around @a sceneBounds (world, metres) padded as @a settings say.
    WindField(const openvdb::BBoxd& sceneBounds, const WindSettings& settings);

    /// The scene a wind field covers: the box of @a solid's active voxel centres (phi_S, not phi_D, so
    /// the domain stays put while snow grows). Simulation and the bindings both take it from here.
    static openvdb::BBoxd sceneBounds(const openvdb::FloatGrid& solid);

    /// Mark cells whose centre is inside @a surface (phi_D < 0) as solid, and close every face whose
    /// segment between the two cell centres passes through it (sampled at half a voxel or less), so a
    /// solid thinner than a wind cell blocks the air as a thick one does; returns whether any changed.
    /// The level set's transform must be axis-aligned (scan conversion's is).
    bool classify(const openvdb::FloatGrid& surface);

    /// Iterate semi-Lagrangian advection and pressure projection from the current field (a warm start
    /// after the first solve) until the change per iteration falls below the tolerance. Throws Cancelled
    /// within a few pressure iterations of @a interrupter being canceled, the field left part-way.
    WindSolveStats solve(Interrupter* interrupter = nullptr);

    /// Air velocity at a world point (m/s): trilinear in the staggered components.
    openvdb::Vec3d velocity(const openvdb::Vec3d& p) const;

    /// The global wind vector.
    const openvdb::Vec3d& globalWind() const { return mWind; }
    /// Cell size (m) and counts.
    double cellSize() const { return mH; }
    openvdb::Coord dims() const { return openvdb::Coord(mN[0], mN[1], mN[2]); }
    const openvdb::Vec3d& origin() const { return mOrigin; }
    /// Velocity component @a axis on face (i, j, k) (face i lies between cells i-1 and i on that axis).
    float face(int axis, int i, int j, int k) const { return mFace[axis][faceIndex(axis, i, j, k)]; }
    bool isSolid(int i, int j, int k) const { return mCell[cellIndex(i, j, k)] == Cell::Solid; }
    /// No air passes face (axis, i, j, k): a solid cell on either side, or a solid between the centres.
    bool isClosed(int axis, int i, int j, int k) const { return mClosed[axis][faceIndex(axis, i, j, k)] != 0; }
    /// Max |div u| h / speed over the free fluid cells.
    double maxDivergence() const;
    /// Largest |velocity| (m/s) on a closed face (isClosed()): the free-slip boundary's check, 0 when
    /// no air passes any solid.
    double maxClosedFaceFlux() const;

    /// The staggered components and pressure as grids named wind_x, wind_y, wind_z, wind_p (index
    /// space of this field), for saving a run's state.
    openvdb::GridPtrVec exportState() const;
    /// Load what exportState() wrote; throws InvalidInput when it does not fit this field.
    void importState(const openvdb::GridPtrVec& grids);
    /// True once solve() ran (or a solved state was imported).
    bool solved() const { return mSolved; }
    /// Cells and faces whose classification changed since the last solve (or import), as a share of
    /// the cells: how far the solved field is from the scene it now has.
    double unsolvedShare() const { return double(mUnsolvedChanges) / double(mCell.size()); }

private:
    enum class Cell : std::uint8_t { Fluid, Boundary, Solid };
    static constexpr const char* kStateNames[6] = {"wind_x", "wind_y", "wind_z", "wind_p", "wind_solid",
                                                   "wind_closed"};
    static constexpr const char* kUnsolvedChangesMeta = "wind_unsolved_changes";  ///< on wind_x

    std::size_t cellIndex(int i, int j, int k) const { return (std::size_t(k) * mN[1] + j) * mN[0] + i; }
    std::size_t faceIndex(int axis, int i, int j, int k) const
    {
        const int nx = mN[0] + (axis == 0), ny = mN[1] + (axis == 1);
        return (std::size_t(k) * ny + j) * nx + i;
    }
    Cell cell(int i, int j, int k) const;
    bool faceIsFree(int axis, int i, int j, int k) const;
    bool insideSolid(int axis, int i, int j, int k) const;
    /// Close the faces of solid cells (the outer ones too), on top of what @a mClosed already holds.
    void closeFacesOfSolidCells();
    /// The cells or closed faces were (re-)classified: refresh what derives from them. insideSolid() and
    /// faceIsFree() are cached per face (the advection samples 32 faces per face and per step, and every
    /// step of a solve asks which faces are free); the pressure system is
    /// rebuilt on use.
    void cellsChanged();
    /// The pressure unknowns and their multigrid hierarchy for the current cells.
    const _internal::PressureSystem& pressureSystem();
    void resetFixedFaces();
    double component(int axis, const openvdb::Vec3d& p) const;
    /// Whether grid position @a g (in cells from the origin) lies outside the domain, where the wind is
    /// the global wind.
    bool outsideDomain(const openvdb::Vec3d& g) const;
    /// Component @a axis at grid position @a g inside the domain: trilinear over the faces that are not
    /// buried in a solid.
    double interpolate(int axis, openvdb::Vec3d g) const;
    /// The vectors one solve()'s advections and projections reuse, so each call neither allocates nor
    /// zeroes (page faults and memset were a quarter of Figure 12's first solve).
    struct SolveScratch;
    void advect(double dt, SolveScratch& scratch);
    /// How closely a projection solves for the pressure.
    enum class Accuracy {
        Rough,  ///< residual down by 1e3: inside the advection loop, whose next step disturbs it anyway
        Exact,  ///< RMS divergence 1e-6 of the wind speed: the field the packages ride
    };
    int project(Accuracy accuracy, SolveScratch& scratch);
    double divergence(int i, int j, int k) const;

    WindSettings mSettings;
    openvdb::Vec3d mWind;
    openvdb::Vec3d mOrigin;
    double mH = 1.0;
    int mN[3] = {1, 1, 1};
    std::vector<Cell> mCell;
    std::vector<float> mFace[3];
    std::vector<std::uint8_t> mClosed[3];  ///< per face: isClosed()
    std::vector<std::uint8_t> mBuried[3];  ///< per face: insideSolid(), see cellsChanged()
    std::vector<std::uint8_t> mFree[3];    ///< per face: faceIsFree(), see cellsChanged()
    std::int64_t mThinFaces = 0;           ///< closed faces with no solid cell on either side
    /// Derived from the cells alone, so copies of this field share it (read-only); null: to rebuild.
    std::shared_ptr<const _internal::PressureSystem> mSystem;
    std::vector<float> mPressure;
    bool mSolved = false;
    std::int64_t mUnsolvedChanges = 0;  ///< see unsolvedShare()
    Interrupter* mInterrupter = nullptr;  ///< of the solve() running, polled by project()
};

} // namespace snow
