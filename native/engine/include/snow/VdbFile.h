// Reading and writing .vdb files with the project's grids and metadata.
#pragma once

#include <openvdb/openvdb.h>

#include <string>

namespace snow {

/// The project version, written into every file as metadata "snowbuild_version".
const char* projectVersion();

/// Make sure OpenVDB's grid and metadata types are registered (idempotent, thread-safe).
void initializeOpenVdb();

/// Write @a grids with file-level @a meta to @a path atomically: a temporary file in the same directory,
/// then a rename, so a reader never sees a half-written file. Adds "snowbuild_version" to the metadata.
/// Throws FileError with the path and the system's reason.
void writeVdbAtomic(const std::string& path, const openvdb::GridPtrVec& grids,
                    const openvdb::MetaMap& meta);

/// Everything in a .vdb file.
struct VdbContents
{
    openvdb::GridPtrVec grids;
    openvdb::MetaMap::Ptr meta;
};

/// Read all grids and the file metadata of @a path. Throws FileError when it is missing or unreadable.
VdbContents readVdb(const std::string& path);

} // namespace snow
