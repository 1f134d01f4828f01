// Internal: one long call at a time on an object whose calls must not interleave (Simulation).
#pragma once

#include "snow/Error.h"

#include <atomic>
#include <string>

namespace snow::_internal {

/// Marks an object busy for one call; a second concurrent call throws Busy instead of interleaving.
class RunningCall
{
public:
    RunningCall(std::atomic<bool>& running, const char* what) : mRunning(running)
    {
        if (mRunning.exchange(true)) {
            throw Busy(std::string("this Simulation is already running a frame in another thread, so ") + what +
                       " was refused; run one Simulation per thread, or call it from one thread at a time");
        }
    }
    ~RunningCall() { mRunning.store(false); }
    RunningCall(const RunningCall&) = delete;
    RunningCall& operator=(const RunningCall&) = delete;

private:
    std::atomic<bool>& mRunning;
};

} // namespace snow::_internal
