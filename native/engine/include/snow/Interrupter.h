// Progress and cancel for long engine calls, in OpenVDB's interrupter pattern so the same object can be
// handed to OpenVDB's own tools (meshToLevelSet, LevelSetTracker, ...).
#pragma once

#include <openvdb/util/NullInterrupter.h>

#include <atomic>

namespace snow {

/// A thread-safe cancel flag plus a progress percentage. Any thread may call cancel(); the engine
/// polls wasInterrupted() often and stops by throwing snow::Cancelled at a safe point.
class Interrupter : public openvdb::util::NullInterrupter
{
public:
    /// Ask the running operation to stop as soon as it can.
    void cancel() { mCanceled.store(true, std::memory_order_relaxed); }
    /// Clear a previous cancel so the object can be reused for the next call.
    void reset()
    {
        mCanceled.store(false, std::memory_order_relaxed);
        mPercent.store(0, std::memory_order_relaxed);
    }
    /// True once cancel() was called.
    bool canceled() const { return mCanceled.load(std::memory_order_relaxed); }
    /// Last progress reported by the running operation, 0..100.
    int percent() const { return mPercent.load(std::memory_order_relaxed); }

    bool wasInterrupted(int percent = -1) override
    {
        if (percent >= 0) mPercent.store(percent, std::memory_order_relaxed);
        return canceled();
    }

private:
    std::atomic<bool> mCanceled{false};
    std::atomic<int> mPercent{0};
};

/// Throw snow::Cancelled when @a interrupter (may be null) was canceled.
void throwIfCanceled(Interrupter* interrupter, int percent = -1);

} // namespace snow
