// Snow buildup on the dual level set (paper sections 4.2-4.5): packages fall from a patch above the
// scene, slide on phi_D, and deposit stable shapes by local level-set unions; one call runs one frame.
#pragma once

#include "snow/Interrupter.h"
#include "snow/Mesh.h"
#include "snow/WindField.h"

#include <openvdb/openvdb.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>

namespace snow {

namespace _internal {
class LeafBackup;
}

/// How a stable site turns a package into snow: the size of the region one deposit may raise, and
/// where what it cannot hold goes.
enum class DepositDomain {
    /// The default, a documented departure from the paper (README, "Deposit rule"): a stable site holds
    /// the whole package where it landed. The paper's stable shape, oriented and judged stable at its
    /// own scale, its rim inside phi_D (resting on a curved surface whose sagitta is under half a
    /// voxel), in a domain of 2 r or, where that cannot hold the package, up to 4 r, its height fitted
    /// by measurement to the package; next to an edge the site first moves away from the drop. Only what
    /// the widest stable shape cannot hold passes on: next to an edge of a moderately sloped object,
    /// inwards, away from it; elsewhere downhill; never in a random direction. Level / 35-degree plates
    /// keep 98 / 91% of their snow at -5 C against the paper's 53 / 42%.
    Hold,
    /// The paper's literal rule: the package's own sphere. A stable shape there holds at most ~22% of
    /// the package (V_s <= 0.91 r^3 of 4.19 r^3), so each package becomes a chain of ~10-30 deposits
    /// whose remainders hop ~10 r in all, in a random direction on level ground.
    PackageSphere,
    /// The paper's inward move with a sphere grown until one stable shape holds the package (1.66 r on
    /// level ground), at most 2.5 r; remainders go to the lowest boundary point as in the paper.
    FitVolume,
};

/// Every setting of a run. Metres, seconds, degrees C; Z is up and gravity is -Z.
struct BuildupSettings
{
    double temperature = -5.0;     ///< degrees C on [-35, 0]; sets the angle of repose
    double radius = 0.05;          ///< radius r of emitted packages (m)
    double alpha = 0.8;            ///< shape smoothing in (0, 1]
    double snowfall = 0.01;        ///< depth of snow per frame over the emitter patch (m)
    double terminalSpeed = 1.0;    ///< snowflake fall speed in still air (m/s), 0.3-3
    int bufferSize = 128;          ///< deposits applied between two (masked) re-initializations
    std::uint64_t seed = 0;        ///< same seed, same snow, on any number of threads
    double minPackageVolume = 0.0; ///< remainders at or below this are not traced (m^3); 0 = a quarter voxel
    int maxSteps = 5000;           ///< steps a package may take before it counts as lost
    DepositDomain depositDomain = DepositDomain::Hold;
    WindSettings wind;             ///< speed 0 (the default): still air
    double flutter = 0.0;          ///< amplitude of seeded random gusts on wind packages (m/s)
};

/// Throws InvalidInput naming the bad setting, its value and its valid range (settingsSchema(),
/// SettingsSchema.h, declares the ranges).
void validateSettings(const BuildupSettings& settings);

/// What one frame did. Volumes in m^3, times in seconds.
struct FrameStats
{
    int frame = 0;
    std::int64_t emitted = 0;      ///< packages emitted from the patch
    std::int64_t deposits = 0;     ///< shape raises applied
    std::int64_t reemitted = 0;    ///< slide packages nudged off a downward-facing surface
    std::int64_t entrained = 0;    ///< times the wind carried a package off a face too steep to hold it
    std::int64_t slid = 0;         ///< packages that slid at least one step
    std::int64_t skipped = 0;      ///< stable points where the deposit test failed (section 4.4)
    std::int64_t lost = 0;         ///< packages that left the domain or ran out of steps
    std::int64_t stuck = 0;        ///< of those, the ones that ran out of steps inside the domain
    std::int64_t remainders = 0;   ///< smaller slide packages made from deposit remainders
    std::int64_t blocked = 0;      ///< of the lost, the ones whose every way on crossed a solid
    std::int64_t crossings = 0;    ///< package moves whose path crossed phi_S: the invariant, always 0
    std::int64_t replanned = 0;    ///< deposits planned beside others and again: one before them wrote what they read
    double volumeEmitted = 0.0;
    double volumeAdded = 0.0;      ///< what V(phi_D) grew by (OpenVDB's LevelSetMeasure), re-initialization included
    double volumeDeposited = 0.0;  ///< the sum of what each raise added, by its own measure (smeared Heaviside)
    double volumeLost = 0.0;       ///< carried out of the domain
    double volumeDiscarded = 0.0;  ///< remainders at or below the minimum package volume
    double timeEmit = 0.0, timeTrace = 0.0, timeDeposit = 0.0, timeReinit = 0.0, timeTotal = 0.0;
    /// Building the coarse collision field: at the frame's start, and after a re-initialization once 2%
    /// of phi_D has changed since the last build (0 where phi_D's band covers the contact test itself).
    double timeCollision = 0.0;
    std::int64_t batches = 0;      ///< re-initializations (one per full propagation buffer)
    std::int64_t reinitVoxels = 0; ///< voxels in the re-initialization masks, summed over batches
    bool windSolved = false;       ///< the wind was (re-)solved this frame: solid cells changed
    WindSolveStats wind;           ///< that solve, when there was one
};

/// The buildup state between frames: phi_S, phi_D, the frame counter and the fractional package
/// carried between frames. runFrame() works on a copy of phi_D, so a cancel leaves the last complete
/// frame intact, and a Simulation restored from a frame's grids continues exactly as the original.
class Simulation
{
public:
    /// Start without snow. @a solid must be a level set whose half width is at least
    /// requiredHalfWidth(): r / dx + 2 voxels, so that the collision test |phi_D| <= r reads real
    /// distances, or 8 voxels for larger packages, whose contact test then reads a coarse collision
    /// field beyond the band.
    Simulation(openvdb::FloatGrid::Ptr solid, const BuildupSettings& settings);

    /// Continue from a saved state (see frame(), emissionCarry()).
    Simulation(openvdb::FloatGrid::Ptr solid, openvdb::FloatGrid::Ptr surface,
               const BuildupSettings& settings, int frame, double emissionCarry,
               const openvdb::GridPtrVec& windState = {});

    /// Emit this frame's snowfall, trace every package until it deposits or is lost, apply deposits
    /// in batches of bufferSize with a masked re-initialization after each, and return the stats.
    /// Throws Cancelled (state unchanged) when @a interrupter is canceled. Runs on phi_D itself when
    /// nothing else holds surface() (keeping each leaf it writes, to put back on a cancel or an error),
    /// else on a copy.
    FrameStats runFrame(Interrupter* interrupter = nullptr);

    const BuildupSettings& settings() const { return mSettings; }
    int frame() const { return mFrame; }
    double emissionCarry() const { return mCarry; }
    const openvdb::FloatGrid::Ptr& solid() const { return mSolid; }
    /// phi_D after the last complete frame, never modified while the pointer returned is held (a frame
    /// then runs on a copy). Throws Busy while a frame runs on phi_D itself in another thread.
    openvdb::FloatGrid::Ptr surface() const;

    /// The wind field's state (grids wind_x, wind_y, wind_z, wind_p) to save beside the surface, so a
    /// restored run warm-starts its next wind solve exactly as the original; empty in still air.
    openvdb::GridPtrVec windState() const;

    /// Where a wind package of @a radius dropped at @a start first touches phi_D (its centre then): the
    /// tracer's fall alone, for checking the flight model. Solves the wind first if needed.
    openvdb::Vec3d landingPoint(const openvdb::Vec3d& start, double radius);

    /// Where snow does not stick (buildNoStickMask(), StickMask.h; null: everywhere it lands stably). Not
    /// part of the saved state: a restored run is given the same mask again, made from the same meshes.
    /// Throws InvalidInput when its transform is not phi_S's.
    void setNoStickMask(openvdb::BoolGrid::Ptr mask);
    const openvdb::BoolGrid::Ptr& noStickMask() const { return mNoStick; }

    /// Half width in voxels that scanConvert() needs for @a radius at @a voxelSize: r / dx + 2 (at least 3),
    /// at most 10. A wider band is accepted and read as it is.
    static double requiredHalfWidth(double radius, double voxelSize);

    /// Peak bytes of the coarse collision field a Simulation of these meshes builds for packages of
    /// @a radius at @a voxelSize (0 where requiredHalfWidth() covers the contact test). A Simulation
    /// whose field would take more than kCollisionBudgetBytes is refused (ResourceLimit).
    static std::size_t estimateCollisionBytes(const std::vector<Mesh>& meshes, double voxelSize, double radius);
    static constexpr double kCollisionBudgetBytes = double(std::size_t(8) << 30);

private:
    void checkGrids() const;
    /// A copy of the wind field, re-classified against @a surface and re-solved if that changed.
    std::shared_ptr<WindField> updatedWind(const openvdb::FloatGrid& surface, FrameStats& stats,
                                           Interrupter* interrupter = nullptr) const;
    /// runFrame() on phi_D itself, each leaf it writes kept first in @a backup, or (null) on a copy.
    FrameStats runFrameOn(_internal::LeafBackup* backup, Interrupter* interrupter);

    openvdb::FloatGrid::Ptr mSolid;
    openvdb::FloatGrid::Ptr mSurface;
    BuildupSettings mSettings;
    int mFrame = 0;
    double mCarry = 0.0;
    std::shared_ptr<WindField> mWind;  ///< null in still air
    openvdb::BoolGrid::Ptr mNoStick;   ///< null: snow sticks wherever it lands stably
    double mSurfaceVolume = 0.0;       ///< V(phi_D) after the last complete frame
    /// Of the last frame's deposits, the share that draped layers: how applyBatch() expects deposits to
    /// reach, a hint to its scheduling that never changes the snow (so not kept with the state).
    double mLayerShare = 0.0;
    /// Set while runFrame() or landingPoint() runs: a second call from another thread is refused, not
    /// interleaved (each would advance the same frame). Held by pointer so the Simulation stays movable.
    std::unique_ptr<std::atomic<bool>> mRunning = std::make_unique<std::atomic<bool>>(false);
    /// Guards mSurface and mInPlace, so that surface() never hands out phi_D while a frame writes it.
    std::unique_ptr<std::mutex> mSurfaceLock = std::make_unique<std::mutex>();
    bool mInPlace = false;  ///< a frame is running on mSurface itself
};

/// Limit TBB's worker threads for all following engine calls; 0 restores the default (all cores).
void setThreadCount(int threads);

} // namespace snow
