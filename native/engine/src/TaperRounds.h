// Internal: the rounds of a draped layer's rim taper in parallel (DrapedLayer::taperWith): which voxels
// the last round lowered, to relax from in this one, kept as bits over the taper cells' slots so a round
// takes them in slot order.
#pragma once

#include <tbb/blocked_range.h>

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace snow::_internal {

/// The voxels queued for the taper's current and next round, a bit a slot. A round's voxels are taken
/// word by word in slot order, each task a stretch of words (range()); the voxels its relaxations lower
/// are queued for the next round by a Queuer. Kept per thread (keptTaperRounds()).
class TaperRounds
{
public:
    /// Words of 64 slots a task of a round takes at least.
    static constexpr std::size_t kWordsPerTask = 16;

    /// Start a search over @a slots slots with nothing queued.
    void begin(std::size_t slots)
    {
        mWords = (slots + 63) / 64;
        mNow.assign(mWords, 0);
        mNext.assign(mWords, 0);
        mFirst.store(mWords, std::memory_order_relaxed);
        mEnd.store(0, std::memory_order_relaxed);
        mRoundFirst = mRoundEnd = 0;
    }
    /// Queue @a slot for the first round (before it, on one thread).
    void queue(std::size_t slot)
    {
        mNext[slot >> 6] |= std::uint64_t(1) << (slot & 63);
        widen(slot >> 6, (slot >> 6) + 1);
    }
    /// Start the next round with what the last queued: false when nothing was.
    bool next()
    {
        std::swap(mNow, mNext);
        mRoundFirst = mFirst.exchange(mWords, std::memory_order_relaxed);
        mRoundEnd = mEnd.exchange(0, std::memory_order_relaxed);
        return mRoundFirst < mRoundEnd;
    }
    /// The round's words, for a parallel_for.
    tbb::blocked_range<std::size_t> range() const { return {mRoundFirst, mRoundEnd, kWordsPerTask}; }
    /// body(slot) for each voxel of the round queued in the words @a r, in slot order; takes them off.
    /// A word belongs to one task, and the round's relaxations queue into the other bits.
    template<typename Body>
    void forEachTaken(const tbb::blocked_range<std::size_t>& r, Body&& body)
    {
        for (std::size_t w = r.begin(); w != r.end(); ++w) {
            std::uint64_t bits = mNow[w];
            if (!bits) continue;
            mNow[w] = 0;
            while (bits) {
                body((w << 6) | std::size_t(__builtin_ctzll(bits)));
                bits &= bits - 1;
            }
        }
    }
    /// A task's queue into the next round: the words it queued into, widening the round's once at its end.
    class Queuer
    {
    public:
        explicit Queuer(TaperRounds& rounds) : mRounds(rounds), mNext(rounds.mNext.data()), mFirst(rounds.mWords) {}
        ~Queuer()
        {
            if (mFirst < mEnd) mRounds.widen(mFirst, mEnd);
        }
        Queuer(const Queuer&) = delete;
        Queuer& operator=(const Queuer&) = delete;
        /// Queue @a slot: a read, and only where its bit is not set yet an atomic or.
        void queue(std::size_t slot)
        {
            const std::size_t w = slot >> 6;
            const std::uint64_t bit = std::uint64_t(1) << (slot & 63);
            if (!(__atomic_load_n(&mNext[w], __ATOMIC_RELAXED) & bit)) __atomic_fetch_or(&mNext[w], bit, __ATOMIC_RELAXED);
            mFirst = std::min(mFirst, w);
            mEnd = std::max(mEnd, w + 1);
        }

    private:
        TaperRounds& mRounds;
        std::uint64_t* mNext;
        std::size_t mFirst, mEnd = 0;
    };
    /// Free the bits if they take more than @a bytes (both are all zero after a search).
    void release(std::size_t bytes)
    {
        if ((mNow.capacity() + mNext.capacity()) * sizeof(std::uint64_t) > bytes) {
            std::vector<std::uint64_t>().swap(mNow);
            std::vector<std::uint64_t>().swap(mNext);
        }
    }

private:
    void widen(std::size_t first, std::size_t end)
    {
        std::size_t known = mFirst.load(std::memory_order_relaxed);
        while (first < known && !mFirst.compare_exchange_weak(known, first, std::memory_order_relaxed)) {
        }
        known = mEnd.load(std::memory_order_relaxed);
        while (end > known && !mEnd.compare_exchange_weak(known, end, std::memory_order_relaxed)) {
        }
    }

    std::vector<std::uint64_t> mNow, mNext;
    std::size_t mWords = 0;
    std::atomic<std::size_t> mFirst{0}, mEnd{0};  ///< the words the next round's voxels lie in
    std::size_t mRoundFirst = 0, mRoundEnd = 0;    ///< this round's
};

/// The calling thread's TaperRounds, kept from layer to layer (a layer's search waits on TBB only in
/// isolation, so no other layer's search runs on the thread meanwhile).
inline TaperRounds& keptTaperRounds()
{
    thread_local TaperRounds rounds;
    return rounds;
}

} // namespace snow::_internal
