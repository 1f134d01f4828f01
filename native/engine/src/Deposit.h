// Internal: the local level-set raise of one deposit (paper section 4.5 done as a CSG union bounded to
// the package sphere, Deposit.cc) and the layer draped where such a raise holds nothing (DrapedLayer.cc
// and the DrapedLayer*.cc beside it); the re-initialization of what a batch of them changed is
// MaskedReinitializer.h's.
#pragma once

#include "BlockSlots.h"
#include "BoxBits.h"
#include "MaskedReinitializer.h"
#include "Package.h"

#include "snow/Interrupter.h"
#include "snow/ShapeFunction.h"

#include <openvdb/openvdb.h>

#include <algorithm>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

namespace snow::_internal {

/// One deposit: F_s about the axis through @a centre along @a normal, bounded by the sphere of radius
/// profile.r about the centre and, below, by the plane at depth @a floor under the tangent plane, so a
/// raise never leaves a ball of snow hanging off an edge (the paper propagates the existing surface
/// outwards, which does not either).
struct DepositShape
{
    openvdb::Vec3d centre;
    openvdb::Vec3d normal;
    ShapeFunction profile;
    double floor = 0.0;
};

/// Fraction of a voxel inside the surface, for a distance @a phi at its centre: what a deposit's and a
/// layer's volumes sum (a one-voxel smeared Heaviside).
inline double insideFraction(double phi, double dx) { return std::clamp(0.5 - phi / dx, 0.0, 1.0); }
/// What lowering a voxel from @a old to @a updated adds to those volumes, in voxels.
inline double insideGain(float old, float updated, double dx) { return insideFraction(updated, dx) - insideFraction(old, dx); }

/// The voxels within @a reach (m) of the world point @a x every way (index space, @a dx a voxel): a box
/// that holds every voxel whose centre lies within that sphere.
inline openvdb::CoordBBox voxelsWithin(const openvdb::Vec3d& x, double reach, double dx)
{
    return openvdb::CoordBBox(openvdb::Coord::floor((x - openvdb::Vec3d(reach)) / dx),
                              openvdb::Coord::floor((x + openvdb::Vec3d(reach)) / dx) + openvdb::Coord(1));
}

/// The volume (m^3) that applyDeposit() would add, without changing anything.
double measureDeposit(const openvdb::FloatGrid& surface, const DepositShape& shape);
/// The voxels measureDeposit() reads for @a shape: a write anywhere else cannot change what it measures.
openvdb::CoordBBox measureReads(const openvdb::FloatGrid& surface, const DepositShape& shape);

/// What one deposit changes: the voxels it lowers with their new values, and the volume that adds.
struct DepositPlan
{
    std::vector<std::pair<openvdb::Coord, float>> writes;
    double added = 0.0;  ///< m^3, measured on phi_D with a one-voxel smeared Heaviside before and after
    bool layer = false;  ///< a DrapedLayer's: re-initialized as kLayerReinit says
};

/// Plan the union of phi_D with the deposit solid, writing only voxels within the band of the new
/// surface. Reads only, so deposits far apart are planned in parallel.
DepositPlan planDeposit(const openvdb::FloatGrid& surface, const DepositShape& shape);
/// The voxels planDeposit() reads for @a shape.
openvdb::CoordBBox planReads(const openvdb::FloatGrid& surface, const DepositShape& shape);

/// Write a plan into phi_D, marking every written voxel in @a changed; each leaf is given to @a backup
/// (if any) before it is first written. Returns the box of the voxels written (DepositWrites.cc).
openvdb::CoordBBox applyPlan(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed, const DepositPlan& plan,
                             LeafBackup* backup = nullptr);

/// planDeposit() then applyPlan(); returns the volume really added (m^3).
double applyDeposit(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed, const DepositShape& shape);

/// A layer of snow draped over phi_D round a surface point x_s: phi_D itself lowered by
/// t(x) = min(h, H, rim) F(d), F the shape function of unit height over the layer's radius R, d the
/// distance of x's foot (its nearest point of the zero crossing) from x_s, H the stable height over R for
/// the slope at the foot (ShapeFunction::stableHeight), rim the most a rise from the nearest rim past the
/// limit allows (taperAtRims): the layer thins out where the surface steepens and is absent past the
/// limit (overhangs, walls). The free voxels near the zero crossing (from the re-initialization's reach
/// under it to the layer's height and that reach above it) and joined to x_s through such voxels take
/// part, and the objects' voxels under them: a layer spreads along the surface, never through a wall or
/// a roof. The air above is marched again as a distance (plan()).
///
/// Why: a deposit F_s stands on the tangent plane at its centre. On a surface curved at the domain's
/// scale (a 10 cm package on the Figure 10 bunny's back, the snow round a ground's corners) the plane's
/// rim cannot get inside phi_D; the domain shrinks to a fraction of the package and holds nothing. In
/// frame 12 of Figure 10, 2,403 of 3,769 deposits held under 0.01% of their package and their
/// remainders wandered for hundreds of hops. Snow landing on a rounded back drapes over it.
class DrapedLayer
{
public:
    /// How a layer keeps its scratch over a box: the march's values in plan(), the rim taper's cells in
    /// the constructor (the results are the same).
    enum class ScratchLayout {
        BySize,    ///< by z-lines for boxes up to kBlockedScratchVoxels, by blocks past that
        ByLines,   ///< z-lines: a neighbour is a fixed stride away; fastest
        ByBlocks,  ///< 8^3 blocks, touched only where the search goes; least memory in a large box
    };

    /// The voxels of layers up to @a widest radius at @a surfacePoint, at most @a maxHeight high (and a
    /// couple of voxels inside the band), stable for the angle of repose @a angleOfRepose (degrees);
    /// @a taperLayout keeps the rim taper's cells.
    DrapedLayer(const openvdb::FloatGrid& surface, const openvdb::FloatGrid& solid,
                const openvdb::Vec3d& surfacePoint, double widest, double angleOfRepose, double maxHeight,
                ScratchLayout taperLayout = ScratchLayout::BySize);

    /// The volume (m^3) the layer of radius @a radius (<= widest), profile smoothing @a alpha and centre
    /// height @a height (<= maxHeight()) adds.
    double measure(double radius, double alpha, double height) const;
    /// That layer's writes, and the volume they add.
    DepositPlan plan(double radius, double alpha, double height, ScratchLayout layout = ScratchLayout::BySize) const;
    double maxHeight() const { return mMaxHeight; }
    /// The voxels of phi_D the layer reads (its box, the windows round it and the feet's stencils, the
    /// farthest a band's width from a voxel of the box): a write anywhere else changes none of its plans.
    openvdb::CoordBBox reads() const;

private:
    struct Voxel
    {
        openvdb::Coord ijk;
        float old;       ///< phi_D now
        float distance;  ///< |x - x_s|
        float stable;    ///< H(x) / R: the highest stable layer there, per unit of radius
        float slack;     ///< tan of the slope the limit leaves at its foot (less kRimMarginDeg)
        float rim = 0.0f;  ///< the highest layer its way from a rim allows (taperAtRims)
    };
    /// The block of voxels round x_s holding every voxel with d < widest (and two more): dense
    /// bookkeeping for the flood, the rim taper and the fast march.
    struct Box
    {
        Box() = default;
        Box(const openvdb::Coord& min, const openvdb::Coord& max) : lo(min), dim(max - min + openvdb::Coord(1)) {}
        bool contains(const openvdb::Coord& ijk) const
        {
            return unsigned(ijk[0] - lo[0]) < unsigned(dim[0]) && unsigned(ijk[1] - lo[1]) < unsigned(dim[1]) &&
                   unsigned(ijk[2] - lo[2]) < unsigned(dim[2]);
        }
        std::size_t at(const openvdb::Coord& ijk) const
        {
            return (std::size_t(ijk[0] - lo[0]) * std::size_t(dim[1]) + std::size_t(ijk[1] - lo[1])) * std::size_t(dim[2]) +
                   std::size_t(ijk[2] - lo[2]);
        }
        std::size_t size() const { return std::size_t(dim[0]) * std::size_t(dim[1]) * std::size_t(dim[2]); }
        openvdb::Coord lo, dim{0, 0, 0};
    };
    /// A grid's values over a box, read straight from its leaves: a table of the box's leaf-sized
    /// blocks, each the leaf's buffer or its tile's value, so a read is a table lookup, not a walk down
    /// the tree (a sparse grid's accessors cost most of a layer's time). Read through reader(), which
    /// falls back on the grid outside the box. It copies nothing: the dense copy it replaces took 4
    /// bytes a voxel of the box for each of the two grids a layer reads, 360 MB for a 0.4 m layer on
    /// the 512^3 bunny; Figure 10 runs within 3% of its time with them. The grid must not change while
    /// a window on it is in use.
    class Window
    {
    public:
        Window() = default;
        Window(const openvdb::FloatGrid& grid, const Box& box);
        /// What the feet's samples and gradients read: the grid's values, through the table inside the
        /// box.
        struct Reader
        {
            using ValueType = float;
            const Window* window;
            openvdb::FloatGrid::ConstAccessor grid;
            __attribute__((always_inline)) float getValue(const openvdb::Coord& ijk) const
            {
                const openvdb::Coord b(ijk[0] >> 3, ijk[1] >> 3, ijk[2] >> 3);
                const Window& w = *window;
                if (!w.mBlocks.contains(b)) return outside(ijk);
                return w.mTable[w.mBlocks.at(b)][offsetIn(ijk)];
            }
            float outside(const openvdb::Coord& ijk) const;  ///< out of line: keeps getValue() inlined
            /// The @a n values from @a ijk along z, into @a out: one table lookup where they lie in one
            /// block.
            __attribute__((always_inline)) void zRun(const openvdb::Coord& ijk, int n, float* out) const
            {
                const Window& w = *window;
                const openvdb::Coord b(ijk[0] >> 3, ijk[1] >> 3, ijk[2] >> 3);
                if ((ijk[2] & 7) + n <= 8 && w.mBlocks.contains(b)) {
                    const float* at = w.mTable[w.mBlocks.at(b)] + offsetIn(ijk);
                    for (int i = 0; i < n; ++i) out[i] = at[i];
                    return;
                }
                for (int i = 0; i < n; ++i) out[i] = getValue(ijk.offsetBy(0, 0, i));
            }
        };
        Reader reader(const openvdb::FloatGrid& grid) const { return Reader{this, grid.getConstAccessor()}; }
        /// Where @a ijk lies in its block: a leaf's offset (blocks are leaf-sized, z fastest).
        static openvdb::Index offsetIn(const openvdb::Coord& ijk) { return openvdb::FloatTree::LeafNodeType::coordToOffset(ijk); }
        /// Where the value at @a ijk (which must lie in the window) is kept: the values after it up to
        /// its block's z face follow it.
        const float* valueAt(const openvdb::Coord& ijk) const
        {
            return mTable[mBlocks.at(openvdb::Coord(ijk[0] >> 3, ijk[1] >> 3, ijk[2] >> 3))] + offsetIn(ijk);
        }

    private:
        Box mBlocks;  ///< in block coordinates (voxel >> 3)
        /// Each block's values (LeafNode offsets, z fastest): its leaf's buffer, or a block of its
        /// tile's value from mTiles (so a read never branches on which).
        std::vector<const float*> mTable;
        std::vector<std::pair<float, std::vector<float>>> mTiles;  ///< one block for each tile value met
    };
    /// How many voxels wider than the box the windows are (the feet lie within a layer's reach).
    static constexpr int kWindowMargin = 4;
    /// plan()'s new values over the box: value holds a voxel's new value where its flags say written,
    /// phi_D's where they say loaded (by the air march, which also keeps there whether it is open air).
    /// The values are not filled, so the pages the march never reaches are never touched; the flags
    /// are a byte a voxel, zeroed. Two layouts (ScratchLayout), one interface: slot(ijk) is where a
    /// voxel is kept, step() its neighbour's slot.
    struct Written
    {
        enum : std::uint8_t { kWritten = 1, kLoaded = 2, kOpenKnown = 4, kOpen = 8 };
    };
    /// By z-lines, as the box: a neighbour is a fixed stride away. Kept by the thread from one plan to
    /// the next, up to kKeptScratchBytes (plan() waits on TBB only in isolation, so no other plan runs
    /// on the thread meanwhile): a fresh one was page-faulted in by every plan, 8% of a Figure 10
    /// layer's time.
    class WrittenByLines : public Written
    {
    public:
        explicit WrittenByLines(const Box& box);
        ~WrittenByLines();
        WrittenByLines(const WrittenByLines&) = delete;
        WrittenByLines& operator=(const WrittenByLines&) = delete;
        std::size_t slot(const openvdb::Coord& ijk) const { return mBox.at(ijk); }
        std::size_t step(std::size_t slot, const openvdb::Coord&, int axis, int side) const
        {
            return std::size_t(std::ptrdiff_t(slot) + side * mStride[axis]);
        }
        float& value(std::size_t slot) { return mValue[slot]; }
        std::uint8_t& flags(std::size_t slot) { return mFlags[slot]; }

    private:
        Box mBox;
        std::ptrdiff_t mStride[3];
        float* mValue;         ///< the thread's kept values (not filled: flags say which are set)
        std::uint8_t* mFlags;  ///< the thread's kept flags, zeroed over the box
    };
    /// By leaf-sized blocks (8^3, z fastest) of the box. By z-lines, the march touched a page in nearly
    /// every column of the box over a level ground: 132 MB of values for a 0.4 m layer's box on the
    /// 512^3 bunny (33 million voxels). The branch at a block's face costs time (Figure 10's
    /// deposits took 6-8% longer all by blocks), hence only in large boxes.
    class WrittenByBlocks : public Written
    {
    public:
        explicit WrittenByBlocks(const Box& box);
        std::size_t slot(const openvdb::Coord& ijk) const { return mSlots.slot(ijk); }
        /// Within a block (seven times in eight) a fixed step, no recomputation.
        std::size_t step(std::size_t slot, const openvdb::Coord& ijk, int axis, int side) const
        {
            if (unsigned((ijk[axis] & 7) + side) < 8u) return slot + std::size_t(std::ptrdiff_t(side) * (64 >> (3 * axis)));
            openvdb::Coord n = ijk;
            n[axis] += side;
            return this->slot(n);
        }
        float& value(std::size_t slot) { return mValue[slot]; }
        std::uint8_t& flags(std::size_t slot) { return mFlags.get()[slot]; }

    private:
        BlockSlots mSlots;
        std::unique_ptr<float[]> mValue;
        /// calloc'ed: zeroed as a vector, a 512^3 layer's 34-39 MB of flags were all written before the
        /// march began.
        CallocArray<std::uint8_t> mFlags;
    };
    /// Boxes of more voxels than this keep their scratch by blocks (ScratchLayout::BySize): 16 MB of
    /// march values, 32 MB of taper cells. By lines, a box's scratch is dense: at 16 million voxels (the
    /// bound before) a layer's taper took 144 MB and its march 80, and a thread kept up to 64 MB of each
    /// from layer to layer; the 512^3 bunny's smaller layers (its remainders') were such boxes, and with
    /// this bound its peak over 2 frames is 645-652 MB instead of 734-739 in the same time (5.5 + 13.3 s
    /// against 5.7 + 14.7). A layer in a box of 5.4 million voxels (BM_DrapedLayerFine) takes 7% longer
    /// by blocks; the 256^3 bunny (boxes about 4 million) runs in the same time and peak. The paper
    /// scenes' boxes are below it (Figure 10's 0.5, Figure 11's 2.8 million voxels).
    static constexpr std::size_t kBlockedScratchVoxels = std::size_t(4) << 20;
    /// Whether scratch over @a voxels voxels is kept by blocks under @a layout.
    static bool byBlocks(ScratchLayout layout, std::size_t voxels)
    {
        return layout == ScratchLayout::ByBlocks || (layout == ScratchLayout::BySize && voxels > kBlockedScratchVoxels);
    }
    /// The most scratch memory (bytes) a thread keeps from one layer to the next.
    static constexpr std::size_t kKeptScratchBytes = std::size_t(64) << 20;
    /// Rims that start the taper's search, from which it runs in parallel rounds (on 2 threads or more).
    static constexpr std::size_t kParallelTaperSeeds = 512;
    /// How far inside the limit slope (degrees) a layer may rise.
    static constexpr double kRimMarginDeg = 5.0;
    /// Sets each voxel's rim from @a rims, the flood's voxels past the limit (DrapedLayerTaper.cc).
    void taperAtRims(const std::vector<openvdb::Coord>& rims, ScratchLayout layout);
    /// The taper's search on @a cells (TaperCellsByLines or ByBlocks) from @a seeds among
    /// @a rims; sets each voxel's rim.
    template<typename Cells>
    void taperWith(Cells& cells, const std::vector<openvdb::Coord>& rims, const std::vector<openvdb::Coord>& seeds);
    /// body(voxel, new value) for each of mVoxels[begin, end) the layer lowers, in order.
    template<typename Body>
    void forEachLowered(std::size_t begin, std::size_t end, double radius, double alpha, double height, Body&& body) const;
    /// measure() sums the voxels by chunks of this many, in parallel (its sums are the same on any number
    /// of threads): a Figure 10 layer holds 39,000 voxels on average, a Figure 9 layer 3,500.
    static constexpr std::size_t kMeasureChunk = 4096;
    /// body(chunk, begin, end) for each chunk of kMeasureChunk of mVoxels, in parallel and isolated (a
    /// thread waiting here runs no other layer, which would reuse its thread's kept scratch).
    template<typename Body>
    void forEachChunk(Body&& body) const;
    std::size_t chunkCount() const { return (mVoxels.size() + kMeasureChunk - 1) / kMeasureChunk; }
    template<typename Store> DepositPlan planWith(double radius, double alpha, double height) const;
    template<typename Store> void marchAirAbove(DepositPlan& plan, Store& written) const;

    const openvdb::FloatGrid& mSurface;
    const openvdb::FloatGrid& mSolid;
    std::vector<Voxel> mVoxels;  ///< near the zero crossing: lowered
    Box mBox;
    Window mPhi, mObjects;  ///< phi_D and phi_S over mBox and kWindowMargin voxels more
    BoxBits mFlooded;    ///< over mBox: the flood's voxels (free, near the zero crossing, joined to x_s)
    BoxBits mOpenAbove;  ///< over mBox: free voxels past the reach next to one of them, found by the flood
    openvdb::Vec3d mSurfacePoint;
    double mWidest = 0.0;
    float mReach = 0.0f;
    double mDx;
    float mBand;
    double mMaxHeight;
};

} // namespace snow::_internal
