#include "MaskedReinitializer.h"

#include "FaceDilation.h"

#include <openvdb/math/Operators.h>
#include <openvdb/tree/LeafManager.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <vector>

namespace snow::_internal {

namespace {

using LeafT = openvdb::FloatTree::LeafNodeType;
using MaskLeafT = openvdb::MaskTree::LeafNodeType;

/// The values one pseudo-time step reads round a leaf: its own and @a Pad voxels into each of its six face
/// neighbours (OpenVDB's biased gradient stencils reach along the axes only: 3 voxels for WENO5, 1 for
/// first-order differences), gathered once a leaf and step, where LevelSetTracker's stencils read them
/// through a tree accessor, 18 lookups a voxel for WENO5.
template<int Pad>
class LeafBlock
{
public:
    static constexpr int kDim = int(LeafT::DIM), kSide = kDim + 2 * Pad;

    /// Gather the values round @a leaf from @a tree (a missing neighbour is a tile: its one value).
    void gather(const openvdb::FloatTree& tree, const LeafT& leaf)
    {
        const float* own = leaf.buffer().data();
        for (int x = 0; x < kDim; ++x)
            for (int y = 0; y < kDim; ++y) std::copy_n(own + (x << 6) + (y << 3), kDim, &at(x, y, 0));
        const openvdb::Coord o = leaf.origin();
        for (int axis = 0; axis < 3; ++axis) {
            for (int side = -1; side <= 1; side += 2) {
                openvdb::Coord n = o;
                n[axis] += side * kDim;
                const LeafT* next = tree.probeConstLeaf(n);
                const float tile = next ? 0.0f : tree.getValue(n);
                const float* from = next ? next->buffer().data() : nullptr;
                // The neighbour's Pad layers next to this leaf's face, past that face in the block; by
                // runs of 8 along z where the face is not a z face.
                for (int layer = 0; layer < Pad; ++layer) {
                    const int src = side < 0 ? kDim - Pad + layer : layer, dst = side < 0 ? layer - Pad : kDim + layer;
                    for (int u = 0; u < kDim; ++u) {
                        if (axis == 2) {
                            for (int v = 0; v < kDim; ++v) at(u, v, dst) = from ? from[(u << 6) + (v << 3) + src] : tile;
                            continue;
                        }
                        float* row = axis == 0 ? &at(dst, u, 0) : &at(u, dst, 0);
                        const int offset = axis == 0 ? (src << 6) + (u << 3) : (u << 6) + (src << 3);
                        if (from) std::copy_n(from + offset, kDim, row);
                        else std::fill_n(row, kDim, tile);
                    }
                }
            }
        }
    }

    /// What OpenVDB's stencils give: the values at offsets from voxel @a offset of the leaf.
    struct Stencil
    {
        using ValueType = float;
        const float* centre;
        template<int i, int j, int k>
        float getValue() const { return centre[(i * kSide + j) * kSide + k]; }
    };

    Stencil stencilAt(openvdb::Index offset) const
    {
        const openvdb::Coord c = LeafT::offsetToLocalCoord(offset);
        return Stencil{&mValues[index(c[0], c[1], c[2])]};
    }

private:
    static int index(int x, int y, int z) { return ((x + Pad) * kSide + (y + Pad)) * kSide + (z + Pad); }
    float& at(int x, int y, int z) { return mValues[index(x, y, z)]; }
    float mValues[kSide * kSide * kSide];
};

/// Keep on only the voxels of @a mask where @a phi is active (its topology's intersection) and |phi| <=
/// @a reach, leaf by leaf in parallel (values only; the topology stays, so no two tasks touch one node,
/// and the leaves left empty stay too: the caller skips them, and the mask is emptied for the next
/// buffer anyway). One pass for both: the tree's topologyIntersection, serial, took longer than the rest
/// of this pass on the slab scene.
void keepActiveNearZeroCrossing(openvdb::MaskTree& mask, const openvdb::FloatTree& phi, float reach)
{
    const bool anyReach = !(reach < std::numeric_limits<float>::max());
    openvdb::tree::LeafManager<openvdb::MaskTree> leaves(mask);
    leaves.foreach([&](openvdb::MaskTree::LeafNodeType& leaf, std::size_t) {
        const openvdb::FloatTree::LeafNodeType* values = phi.probeConstLeaf(leaf.origin());
        if (!values) {  // a tile: no voxel of it is re-initialized (an active one only where any reach goes)
            if (!(anyReach && phi.isValueOn(leaf.origin()))) leaf.setValuesOff();
            return;
        }
        for (openvdb::Index i = 0; i < openvdb::MaskTree::LeafNodeType::SIZE; ++i) {
            if (leaf.isValueOn(i) && (!values->isValueOn(i) || (!anyReach && std::abs(values->getValue(i)) > reach))) {
                leaf.setValueOff(i);
            }
        }
    });
}

/// The masked voxels of one leaf of phi_D and the buffer a step writes their new values into.
struct MaskedLeaf
{
    LeafT* leaf;
    const MaskLeafT* mask;
    LeafT::Buffer next;
};

/// One forward-Euler step of |grad phi| = 1 on the masked voxels, LevelSetTracker's Normalizer::eval to
/// the letter (the same OpenVDB operators on the same values, so the same floats): the new values go
/// into each leaf's next buffer, blended as @a alpha * next + (1 - alpha) * the step (alpha 0: the step
/// alone), and are then swapped with the leaf's own. Every step reads only the values before it, so the
/// result does not depend on the order or the threads.
template<openvdb::math::BiasedGradientScheme Scheme>
void eulerStep(const openvdb::FloatTree& tree, std::vector<MaskedLeaf>& leaves, float dt, float invDx, float alpha,
               Interrupter* interrupter)
{
    constexpr int pad = Scheme == openvdb::math::FIRST_BIAS ? 1 : 3;
    using Block = LeafBlock<pad>;
    const float beta = 1.0f - alpha;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size(), 8), [&](const tbb::blocked_range<std::size_t>& r) {
        if (interrupter && interrupter->canceled()) return;
        auto block = std::make_unique<Block>();
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            MaskedLeaf& m = leaves[i];
            block->gather(tree, *m.leaf);
            float* result = m.next.data();
            for (auto it = m.mask->cbeginValueOn(); it; ++it) {
                const openvdb::Index n = it.pos();
                const typename Block::Stencil stencil = block->stencilAt(n);
                const float normSqGradPhi = openvdb::math::ISGradientNormSqrd<Scheme>::result(stencil);
                const float phi0 = stencil.template getValue<0, 0, 0>();
                float v = phi0 / (openvdb::math::Sqrt(openvdb::math::Pow2(phi0) + normSqGradPhi) +
                                  openvdb::math::Tolerance<float>::value());
                v = phi0 - dt * v * (openvdb::math::Sqrt(normSqGradPhi) * invDx - 1.0f);
                result[n] = alpha != 0.0f ? alpha * result[n] + beta * v : v;
            }
        }
    });
    throwIfCanceled(interrupter);
    // The values swapped, not the buffers: accessors cache a leaf's buffer pointer, and one cached
    // before this step would go on reading the old buffer (freed with the scratch).
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size(), 64), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
            float* values = leaves[i].leaf->buffer().data();
            std::swap_ranges(values, values + LeafT::SIZE, leaves[i].next.data());
        }
    });
}

/// LevelSetTracker::normalize's steps on the masked voxels of phi_D itself: @a steps forward-Euler steps
/// (TVD_RK1, 0.3 voxels each) or second-order Runge-Kutta steps (TVD_RK2, 0.9 voxels, each an Euler step
/// and a blend of half the old values with another), in OpenVDB's order of buffers.
template<openvdb::math::BiasedGradientScheme Scheme>
void normalizeMasked(const openvdb::FloatTree& tree, std::vector<MaskedLeaf>& leaves, const ReinitOptions& options,
                     float dx, Interrupter* interrupter)
{
    const bool rk2 = options.stepping == ReinitStepping::RungeKutta2;
    const float dt = dx * (rk2 ? 0.9f : 0.3f), invDx = 1.0f / dx;
    for (MaskedLeaf& m : leaves) m.next = m.leaf->buffer();
    for (int step = 0; step < options.steps; ++step) {
        eulerStep<Scheme>(tree, leaves, dt, invDx, 0.0f, interrupter);
        // The second stage blends with the values before the first, which the swap left in next.
        if (rk2) eulerStep<Scheme>(tree, leaves, dt, invDx, 0.5f, interrupter);
    }
}

} // namespace

MaskedReinitializer::MaskedReinitializer(const openvdb::FloatGrid& surface, const ReinitOptions& options)
    : mOptions(options),
      mReach(float(std::min(options.reachVoxels * surface.voxelSize()[0], double(std::numeric_limits<float>::max()))))
{
}

std::size_t MaskedReinitializer::operator()(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed,
                                            Interrupter* interrupter, LeafBackup* backup)
{
    if (!changed.tree().cbeginLeaf()) return 0;  // no leaf, so no voxel (its upper nodes may be kept)
    // Upwind differences of the changed voxels' neighbours change too.
    dilateFacesOnce(changed.tree());
    keepActiveNearZeroCrossing(changed.tree(), surface.tree(), mReach);
    const std::size_t voxels = changed.tree().activeVoxelCount();

    // On phi_D itself, only the changed leaves double-buffered. LevelSetTracker::normalize(mask) walks
    // and double-buffers every leaf of the grid it is given, so it was given a copy of the changed leaves
    // and a halo for its stencil (new leaves, page-faulted in on every call), its results were copied
    // back, and it read each voxel's stencil through an accessor. The steps here are its own, value for
    // value: the paper scenes' snow is bit for bit the tracker's. A buffer of 128 deposits on level
    // ground (BM_ReinitializeChanged) took 11.9 ms through the tracker and takes 1.3 ms so.
    std::vector<MaskedLeaf> leaves;
    leaves.reserve(changed.tree().leafCount());
    for (auto it = changed.tree().cbeginLeaf(); it; ++it) {
        if (LeafT* leaf = surface.tree().probeLeaf(it->origin()); leaf && !it->isEmpty()) {
            if (backup) backup->keep(leaf->origin());  // serially: the backup is not thread-safe
            leaves.push_back({leaf, &*it, LeafT::Buffer()});
        }
    }
    const float dx = float(surface.voxelSize()[0]);
    if (mOptions.scheme == ReinitScheme::FirstOrder) {
        normalizeMasked<openvdb::math::FIRST_BIAS>(surface.tree(), leaves, mOptions, dx, interrupter);
    } else {
        normalizeMasked<openvdb::math::HJWENO5_BIAS>(surface.tree(), leaves, mOptions, dx, interrupter);
    }
    return voxels;
}

std::size_t reinitializeChanged(openvdb::FloatGrid& surface, openvdb::MaskGrid& changed, const ReinitOptions& options)
{
    return MaskedReinitializer(surface, options)(surface, changed);
}

} // namespace snow::_internal
