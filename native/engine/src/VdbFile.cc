#include "snow/VdbFile.h"

#include "snow/Error.h"

#include <openvdb/io/File.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <fcntl.h>
#include <sstream>
#include <sys/stat.h>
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

namespace _internal {

// OpenVDB writes a seekable archive (grid offsets filled in, as io::File reads them) only through a
// path it opens itself. An Archive subclass reaches the same writer for a stream of our own.
class SeekableArchive : public openvdb::io::Archive
{
public:
    void writeTo(std::ostream& os, const openvdb::GridPtrVec& grids, const openvdb::MetaMap& meta) const
    {
        Archive::write(os, grids, /*seekable=*/true, meta);
    }
};

std::string systemReason(int error)
{
    if (error == EFBIG || error == ENOSPC || error == EDQUOT) {
        return std::string(std::strerror(error)) + "; free disk space or raise the file-size limit";
    }
    return std::strerror(error);
}

// A new file at @a path that is ours alone: never a link or file planted there (O_EXCL | O_NOFOLLOW).
// A leftover of that name (a killed bake's temporary, or a planted link) is unlinked, not followed.
int createExclusive(const std::string& path)
{
    for (int attempt = 0; attempt < 2; ++attempt) {
        const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
        if (fd >= 0) return fd;
        if (errno != EEXIST || attempt > 0) break;
        ::unlink(path.c_str());
    }
    throw FileError("cannot create '" + path + "': " + systemReason(errno));
}

void writeAll(int fd, const std::string& bytes, const std::string& path)
{
    std::size_t done = 0;
    while (done < bytes.size()) {
        const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) throw FileError("cannot write '" + path + "': " + systemReason(n < 0 ? errno : ENOSPC));
        done += std::size_t(n);
    }
    if (::fsync(fd) != 0) throw FileError("cannot write '" + path + "' to disk: " + systemReason(errno));
}

// The bytes on disk are the bytes meant, and OpenVDB reads every grid back from them.
void verifyWritten(const std::string& path, std::size_t size, std::size_t gridCount)
{
    struct stat st{};
    if (::lstat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode) || std::size_t(st.st_size) != size) {
        throw FileError("'" + path + "' did not reach the disk whole (" + std::to_string(st.st_size) + " of " +
                        std::to_string(size) + " bytes); free disk space and try again");
    }
    openvdb::io::File file(path);
    file.open(/*delayLoad=*/false);
    const auto grids = file.getGrids();
    file.close();
    if (!grids || grids->size() != gridCount) {
        throw FileError("'" + path + "' does not read back with its " + std::to_string(gridCount) + " grids");
    }
}

void syncDirectory(const std::filesystem::path& dir)
{
    const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd < 0) return;
    ::fsync(fd);
    ::close(fd);
}

} // namespace _internal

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
    openvdb::MetaMap fileMeta(meta);
    fileMeta.insertMeta("snowbuild_version", openvdb::StringMetadata(projectVersion()));
    std::ostringstream buffer(std::ios::out | std::ios::binary);
    try {
        _internal::SeekableArchive().writeTo(buffer, grids, fileMeta);
    } catch (const std::exception& e) {
        throw FileError("cannot write '" + path + "': " + e.what());
    }
    const std::string bytes = std::move(buffer).str();

    const std::string temporary = path + ".tmp" + std::to_string(::getpid());
    int fd = _internal::createExclusive(temporary);
    try {
        _internal::writeAll(fd, bytes, temporary);
        const int closed = ::close(fd);
        fd = -1;
        if (closed != 0) throw FileError("cannot write '" + temporary + "': " + _internal::systemReason(errno));
        _internal::verifyWritten(temporary, bytes.size(), grids.size());
    } catch (const std::exception& e) {
        if (fd >= 0) ::close(fd);
        ::unlink(temporary.c_str());
        if (dynamic_cast<const FileError*>(&e)) throw;
        throw FileError("'" + temporary + "' does not read back: " + e.what() + "; check the disk");
    }
    if (std::rename(temporary.c_str(), path.c_str()) != 0) {
        const std::string reason = std::strerror(errno);
        ::unlink(temporary.c_str());
        throw FileError("cannot move the new file into place at '" + path + "': " + reason);
    }
    _internal::syncDirectory(dir);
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

openvdb::MetaMap::Ptr readVdbMetadata(const std::string& path)
{
    initializeOpenVdb();
    try {
        openvdb::io::File file(path);
        file.open();  // delayed loading: the grids stay on disk
        openvdb::MetaMap::Ptr meta = file.getMetadata();
        file.close();
        return meta;
    } catch (const std::exception& e) {
        throw FileError("cannot read '" + path + "': " + e.what());
    }
}

} // namespace snow
