// Reading and writing .vdb files with the project's grids and metadata.
#pragma once

#include <openvdb/openvdb.h>

#include <cstddef>
#include <string>

namespace snow {

/// The project version, written into every file as metadata "snowbuild_version".
const char* projectVersion();

/// Make sure OpenVDB's grid and metadata types are registered (idempotent, thread-safe).
void initializeOpenVdb();

/// Write @a grids with file-level @a meta to @a path so that a file under that name is always whole:
/// the bytes go to a temporary created with O_EXCL | O_NOFOLLOW in the same directory (never a link or
/// a file planted there), are fsync'ed, checked for size and read back (a small archive, made in memory
/// first, compared byte for byte; a large one, written as it is made, read back grid by grid), and only
/// then renamed into place (the directory synced too). Adds "snowbuild_version" to the metadata. Throws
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

/// Limits of readVdb(): what reading a file may cost, judged from the file's own description of its grids
/// before any grid is read.
struct VdbReadOptions
{
    /// Refuse files whose grids claim more memory than this in all (OpenVDB's file_mem_bytes statistics),
    /// the same budget as ScanOptions::memoryBudgetBytes.
    std::size_t memoryBudgetBytes = std::size_t(8) << 30;
    /// Files up to this size are read whole into memory first, then parsed there: OpenVDB seeks and tells
    /// between nearly every read, two system calls each on a file (a 7.6 MB frame: 7,600 reads and 15,000
    /// seeks, 0.05 s; from memory 0.016 s). Larger files, whose copy would add to the peak memory, are
    /// read through a file buffer.
    std::size_t imageBytes = std::size_t(64) << 20;
};

/// Read all grids and the file metadata of @a path, in memory and time bounded by the file's size and
/// @a options: every length, count and grid position in the file is checked to lie within the file before
/// OpenVDB reads it, and the grids' claimed memory against the budget, so a file cut short (a full disk) or
/// not written by this project is refused at once instead of read on. Throws FileError naming the file
/// ("truncated or not a Snow Buildup frame: N bytes, its contents claim M") when it is missing, cut short or
/// malformed; ResourceLimit when its grids claim more than the budget.
VdbContents readVdb(const std::string& path, const VdbReadOptions& options = VdbReadOptions());

/// Read only the file metadata of @a path (its header and grid descriptors, not the grids), with the same
/// checks as readVdb() (a file whose grids lie past its end is refused): cheap for any file, so a file of
/// unknown origin can be identified before anything large is read. Throws FileError when it is missing,
/// cut short or malformed.
openvdb::MetaMap::Ptr readVdbMetadata(const std::string& path);

} // namespace snow
