#include "snow/VdbFile.h"

#include "snow/Error.h"

#include <openvdb/io/File.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <unistd.h>

#ifndef SNOWBUILD_VERSION
#define SNOWBUILD_VERSION "0.0.0"
#endif

namespace snow {

const char* projectVersion() { return SNOWBUILD_VERSION; }

void initializeOpenVdb()
{
    static std::once_flag once;
    std::call_once(once, [] { openvdb::initialize(); });
}

void writeVdbAtomic(const std::string& path, const openvdb::GridPtrVec& grids, const openvdb::MetaMap& meta)
{
    initializeOpenVdb();
    namespace fs = std::filesystem;
    const fs::path target(path);
    const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
    std::error_code ec;
    if (!fs::is_directory(dir, ec)) {
        throw FileError("cannot write '" + path + "': directory '" + dir.string() +
                        "' does not exist; create it first");
    }
    const std::string temporary = path + ".tmp" + std::to_string(::getpid());
    openvdb::MetaMap fileMeta(meta);
    fileMeta.insertMeta("snowbuild_version", openvdb::StringMetadata(projectVersion()));
    try {
        openvdb::io::File file(temporary);
        file.write(grids, fileMeta);
        file.close();
    } catch (const std::exception& e) {
        std::remove(temporary.c_str());
        throw FileError("cannot write '" + path + "': " + e.what() + "; check the directory is writable "
                        "and the disk has space");
    }
    if (std::rename(temporary.c_str(), path.c_str()) != 0) {
        const std::string reason = std::strerror(errno);
        std::remove(temporary.c_str());
        throw FileError("cannot move the new file into place at '" + path + "': " + reason);
    }
}

VdbContents readVdb(const std::string& path)
{
    initializeOpenVdb();
    VdbContents contents;
    try {
        openvdb::io::File file(path);
        file.open();
        contents.grids = *file.getGrids();
        contents.meta = file.getMetadata();
        file.close();
    } catch (const std::exception& e) {
        throw FileError("cannot read '" + path + "': " + e.what());
    }
    return contents;
}

} // namespace snow
