// Reading and writing .vdb files with the project's grids and metadata.
#pragma once

#include <openvdb/openvdb.h>

#include <string>

namespace snow {

/// The project version, written into every file as metadata "snowbuild_version".
const char* projectVersion();

/// Make sure OpenVDB's grid and metadata types are registered (idempotent, thread-safe).
void initializeOpenVdb();

/// Write @a grids with file-level @a meta to @a path so that a file under that name is always whole:
/// the bytes go to a temporary created with O_EXCL | O_NOFOLLOW in the same directory (never a link or
/// a file planted there), are fsync'ed, checked for size and read back with every grid, and only then
/// renamed into place (the directory synced too). Adds "snowbuild_version" to the metadata. Throws
/// FileError naming the file and the system's reason (a full disk and a file-size limit say so), and
/// leaves nothing behind.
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

/// Read only the file metadata of @a path (its header and grid descriptors, not the grids): cheap for
/// any file, so a file of unknown origin can be identified before anything large is read. Throws
/// FileError when it is missing or unreadable.
openvdb::MetaMap::Ptr readVdbMetadata(const std::string& path);

} // namespace snow
