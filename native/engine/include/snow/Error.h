// Error types of the engine. Each carries a message that says what was wrong and how to fix it;
// the bindings map them onto Python exceptions (InvalidInput -> ValueError, the rest -> RuntimeError).
#pragma once

#include <stdexcept>
#include <string>

namespace snow {

/// Input the caller can fix: a bad mesh, a bad setting. Maps to Python's ValueError.
class InvalidInput : public std::invalid_argument
{
public:
    using std::invalid_argument::invalid_argument;
};

/// A request that would exceed a resource limit (memory budget, grid extent). Maps to RuntimeError.
class ResourceLimit : public std::runtime_error
{
public:
    using std::runtime_error::runtime_error;
};

/// A failure while reading or writing files. Maps to OSError.
class FileError : public std::runtime_error
{
public:
    using std::runtime_error::runtime_error;
};

/// An object already running a long call was asked to start another (one Simulation frame at a time).
/// Maps to RuntimeError.
class Busy : public std::runtime_error
{
public:
    using std::runtime_error::runtime_error;
};

/// The caller asked a long operation to stop (see Interrupter). Maps to snowbuild.Cancelled.
class Cancelled : public std::runtime_error
{
public:
    Cancelled() : std::runtime_error("operation canceled") {}
    using std::runtime_error::runtime_error;
};

} // namespace snow
