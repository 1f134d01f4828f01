#include "snow/VdbFile.h"

#include "snow/Error.h"

#include "FileOutBuf.h"
#include "ImageStreamBuf.h"
#include "MemoryOutBuf.h"

#include <openvdb/io/Archive.h>
#include <openvdb/io/GridDescriptor.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <vector>
#include <fcntl.h>
#include <ostream>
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

/// OpenVDB's archive of @a grids written to @a fd (the temporary file @a temporary, for @a path) as it is
/// made, not gathered in memory first; returns its length.
std::size_t writeArchive(int fd, const openvdb::GridPtrVec& grids, const openvdb::MetaMap& meta, const std::string& path,
                         const std::string& temporary)
{
    FileOutBuf buffer(fd);
    std::ostream os(&buffer);
    try {
        SeekableArchive().writeTo(os, grids, meta);
    } catch (const std::exception& e) {
        // After a failed write, what OpenVDB throws follows from it: the write's reason is reported below.
        if (buffer.error() == 0) throw FileError("cannot write '" + path + "': " + e.what());
    }
    if (!buffer.finish()) throw FileError("cannot write '" + temporary + "': " + systemReason(buffer.error()));
    if (!os) throw FileError("cannot write '" + temporary + "': the stream failed; check the disk");
    return std::size_t(buffer.size());
}

/// Archives of grids taking up to this much memory are made in memory first (their bytes then known, the
/// file's bytes read back are compared with them); larger ones are written as they are made (FileOutBuf).
/// The archive and the file's image read back are each a fraction of it (compressed values): a frame of
/// the slab scene (880,000 voxels in its three grids) takes 14 MB in memory, 2.2 MB on disk.
constexpr openvdb::Index64 kArchiveInMemoryBytes = openvdb::Index64(32) << 20;

bool archiveFitsInMemory(const openvdb::GridPtrVec& grids)
{
    openvdb::Index64 bytes = 0;
    for (const auto& grid : grids) bytes += grid ? grid->memUsage() : 0;
    return bytes <= kArchiveInMemoryBytes;
}

/// OpenVDB's archive of @a grids, made in memory, then written to @a fd (the temporary @a temporary, for
/// @a path); returns its bytes.
std::vector<char> writeArchiveImage(int fd, const openvdb::GridPtrVec& grids, const openvdb::MetaMap& meta,
                                    const std::string& path, const std::string& temporary)
{
    MemoryOutBuf image(std::size_t(kArchiveInMemoryBytes / 8));
    {
        std::ostream os(&image);
        try {
            SeekableArchive().writeTo(os, grids, meta);
        } catch (const std::exception& e) {
            throw FileError("cannot write '" + path + "': " + e.what());
        }
        if (!os) throw FileError("cannot write '" + path + "': the archive could not be made in memory");
    }
    std::vector<char> bytes = image.release();
    FileOutBuf out(fd);
    if (out.sputn(bytes.data(), std::streamsize(bytes.size())) != std::streamsize(bytes.size()) || !out.finish()) {
        throw FileError("cannot write '" + temporary + "': " + systemReason(out.error() ? out.error() : EIO));
    }
    return bytes;
}

// ---- Reading a file of unknown origin in bounded memory and time --------------------------------------
//
// OpenVDB's own reader (io::File) trusts every length, count and offset it reads: a file cut short inside
// its metadata leaves a string length unread, and the garbage in its place asks for gigabytes (a frame cut
// by a full disk took 8.5 GB and 62 s before it failed). So every part of the file's structure is first
// walked here without allocating what it describes, checked to lie within the file (or within the grid that
// holds it), and only then handed to OpenVDB, on a stream that throws at its end instead of reading on.

/// Memory assumed per stored byte for a grid without OpenVDB's statistics metadata (file_mem_bytes):
/// a leaf's values compress to a few bytes of disk, at most tens of times less than they take in memory.
constexpr double kMemoryPerStoredByte = 64.0;
/// The smallest MetaMap entry on disk: the lengths of its name, type and value.
constexpr std::uint64_t kMinMetaEntryBytes = 12;
/// The smallest grid descriptor on disk: three string lengths and three stream positions.
constexpr std::uint64_t kMinDescriptorBytes = 3 * 4 + 3 * 8;
/// Header bytes after the magic number and format version: library version, grid-offsets flag, UUID.
constexpr std::uint64_t kHeaderTailBytes = 2 * 4 + 1 + 36;

// A part of the file would end at byte @a claimed, past the end of the region that must hold it.
struct ShortFile
{
    std::uint64_t claimed;
};

// A file that is a VDB but not one this project can read safely (wrong version, no grid offsets, grid
// positions out of order), with the reason.
struct Unreadable
{
    std::string reason;
};

// Steps over the bytes of a .vdb file's structure without allocating anything they describe, so that every
// length and count OpenVDB will read is known to lie within @a end before OpenVDB allocates for it.
class LayoutWalker
{
public:
    LayoutWalker(std::istream& is, std::uint64_t end) : mIs(is), mEnd(end) {}

    std::uint64_t position() const { return std::uint64_t(mIs.tellg()); }

    void need(std::uint64_t bytes) const
    {
        const std::uint64_t at = position();
        if (at > mEnd || bytes > mEnd - at) {
            throw ShortFile{bytes > std::numeric_limits<std::uint64_t>::max() - at ?
                            std::numeric_limits<std::uint64_t>::max() : at + bytes};
        }
    }

    template<typename T>
    T raw()
    {
        need(sizeof(T));
        T value{};
        mIs.read(reinterpret_cast<char*>(&value), sizeof(T));
        return value;
    }

    void skip(std::uint64_t bytes)
    {
        need(bytes);
        mIs.seekg(std::streamoff(bytes), std::ios_base::cur);
    }

    void skipString() { skip(raw<std::uint32_t>()); }

    void skipMetaMap()
    {
        const std::uint32_t count = raw<std::uint32_t>();
        need(std::uint64_t(count) * kMinMetaEntryBytes);
        for (std::uint32_t i = 0; i < count; ++i) {
            skipString();                     // name
            skipString();                     // type
            skip(raw<std::uint32_t>());       // value
        }
    }

private:
    std::istream& mIs;
    std::uint64_t mEnd;
};

// Walk a part with @a walk (which throws ShortFile when it does not fit), then go back and let OpenVDB
// @a read it.
template<typename Walk, typename Read>
void walkThenRead(std::istream& is, Walk&& walk, Read&& read)
{
    const std::streampos start = is.tellg();
    walk();
    is.seekg(start);
    read();
}

// "1.23 GiB", as the scan conversion's budget messages say it (defined in ScanConvert.cc).
std::string gib(double bytes);

// The memory a grid will take once read, as its own statistics metadata (written by OpenVDB next to every
// grid) says: file_mem_bytes, and at least 4 bytes for each of its file_voxel_count voxels. Without them,
// kMemoryPerStoredByte per byte the grid stores. (file_bbox_min/max are not used: a level set's band fills
// a tiny fraction of its bounding box, so the box's volume would refuse every large frame.)
double claimedMemory(const openvdb::MetaMap& meta, const openvdb::io::GridDescriptor& gd)
{
    double bytes = -1.0;
    if (auto mem = meta.getMetadata<openvdb::Int64Metadata>(openvdb::GridBase::META_FILE_MEM_BYTES)) {
        bytes = std::max(bytes, double(mem->value()));
    }
    if (auto voxels = meta.getMetadata<openvdb::Int64Metadata>(openvdb::GridBase::META_FILE_VOXEL_COUNT)) {
        bytes = std::max(bytes, 4.0 * double(voxels->value()));
    }
    if (bytes < 0.0) bytes = kMemoryPerStoredByte * double(gd.getEndPos() - gd.getGridPos());
    return bytes;
}

/// Reads one .vdb file whose structure is checked, part by part, against the file's size before OpenVDB
/// reads it (see LayoutWalker), and whose grids are read only once their claimed memory fits a budget.
/// An Archive, so that it reaches OpenVDB's own header and grid readers for a stream of its own: one
/// opened here, that throws at its end rather than reading on.
class BoundedVdbReader : public openvdb::io::Archive
{
public:
    /// Open @a path (read whole into memory first up to @a imageBytes, VdbReadOptions::imageBytes) and
    /// read its header, file metadata and grid descriptors. Throws ShortFile, Unreadable, FileError
    /// (cannot open) or what OpenVDB throws for a malformed part.
    BoundedVdbReader(const std::string& path, std::size_t imageBytes) : mPath(path)
    {
        std::error_code ec;
        if (!std::filesystem::is_regular_file(path, ec)) {
            throw FileError("cannot read '" + path + "': " +
                            (std::filesystem::exists(path, ec) ? "not a regular file" : "no such file"));
        }
        if (!mFile.open(path, std::ios_base::in | std::ios_base::binary)) {
            throw FileError("cannot read '" + path + "': " + std::strerror(errno));
        }
        const std::streamoff end = mFile.pubseekoff(0, std::ios_base::end, std::ios_base::in);
        if (end < 0 || mFile.pubseekpos(0, std::ios_base::in) != 0) {
            throw FileError("cannot read '" + path + "': it cannot be sought in");
        }
        mSize = std::uint64_t(end);
        if (mSize <= imageBytes) {  // read whole, once; what a shrinking file lacks reads as its end
            mImage.resize(std::size_t(mSize));
            mImage.resize(std::size_t(std::max<std::streamsize>(0, mFile.sgetn(mImage.data(), std::streamsize(mSize)))));
            mFile.close();
            mSize = mImage.size();
            mImageBuf = std::make_unique<ImageStreamBuf>(mImage);
            mStream.rdbuf(mImageBuf.get());
        } else {
            mStream.rdbuf(&mFile);
        }
        mStream.exceptions(std::ios_base::failbit | std::ios_base::badbit);
        readFileHeader();
        readDescriptors();
    }

    std::uint64_t size() const { return mSize; }
    const openvdb::MetaMap::Ptr& metadata() const { return mMeta; }
    /// How many grids the file describes (their descriptors read, their positions within the file).
    std::size_t gridCount() const { return mEntries.size(); }
    /// Whether the file, read whole, holds exactly @a bytes.
    bool holds(const std::vector<char>& bytes) const
    {
        return !mFile.is_open() && mImage.size() == bytes.size() &&
               std::memcmp(mImage.data(), bytes.data(), bytes.size()) == 0;
    }

    /// Read every grid, refusing first (ResourceLimit) when the grids' statistics claim more than
    /// @a memoryBudgetBytes in all.
    openvdb::GridPtrVec readGrids(std::size_t memoryBudgetBytes)
    {
        double claimed = 0.0;
        for (const Entry& e : mEntries) claimed += claimedGridMemory(e);
        if (claimed > double(memoryBudgetBytes)) {
            throw ResourceLimit("'" + mPath + "' is not a Snow Buildup frame that fits in memory: its grids "
                                "claim about " + gib(claimed) + ", over the memory budget of " +
                                gib(double(memoryBudgetBytes)) + "; move it away");
        }
        openvdb::GridPtrVec grids;
        NamedGridMap named;
        for (const Entry& e : mEntries) {
            readEntry(e);
            grids.push_back(e.grid);
            named[e.descriptor.uniqueName()] = e.grid;
        }
        for (const Entry& e : mEntries) connectInstance(e.descriptor, named);
        return grids;
    }

    /// Read every grid, each dropped before the next is read (a write's read-back): one grid in memory
    /// at a time, not the whole file's. Returns how many were read.
    std::size_t readEachGrid()
    {
        for (Entry& e : mEntries) {
            readEntry(e);
            e.grid.reset();
        }
        return mEntries.size();
    }

private:
    struct Entry
    {
        openvdb::io::GridDescriptor descriptor;
        openvdb::GridBase::Ptr grid;
    };

    void readEntry(const Entry& e)
    {
        e.descriptor.seekToGrid(mStream);
        Archive::readGrid(e.grid, e.descriptor, mStream);
    }

    void readFileHeader()
    {
        LayoutWalker walk(mStream, mSize);
        if (walk.raw<std::int64_t>() != openvdb::OPENVDB_MAGIC) throw Unreadable{"it is not a VDB file"};
        const auto version = walk.raw<std::uint32_t>();
        if (version < openvdb::OPENVDB_FILE_VERSION_NODE_MASK_COMPRESSION ||
            version > openvdb::OPENVDB_FILE_VERSION) {
            throw Unreadable{"it is in VDB format " + std::to_string(version) + ", not 222 to " +
                             std::to_string(openvdb::OPENVDB_FILE_VERSION)};
        }
        walk.skip(kHeaderTailBytes);
        mStream.seekg(0);
        Archive::readHeader(mStream);
        if (!inputHasGridOffsets()) throw Unreadable{"it was written as a stream, without grid offsets"};
        // Tag the stream with the file's format, as io::File::open does, so the grids read as written.
        mStreamMeta = std::make_shared<openvdb::io::StreamMetadata>();
        mStreamMeta->setSeekable(true);
        openvdb::io::setStreamMetadataPtr(mStream, mStreamMeta, /*transfer=*/false);
        setFormatVersion(mStream);
        setLibraryVersion(mStream);
        setDataCompression(mStream);
        mMeta = std::make_shared<openvdb::MetaMap>();
        walkThenRead(mStream, [&] { walk.skipMetaMap(); }, [&] { mMeta->readMeta(mStream); });
    }

    void readDescriptors()
    {
        LayoutWalker walk(mStream, mSize);
        const auto count = walk.raw<std::int32_t>();
        if (count < 0) throw Unreadable{"its grid count is negative"};
        walk.need(std::uint64_t(count) * kMinDescriptorBytes);
        for (std::int32_t i = 0; i < count; ++i) {
            Entry e;
            walkThenRead(mStream, [&] { walk.skipString(); walk.skipString(); walk.skipString(); walk.skip(24); },
                         [&] { e.grid = e.descriptor.read(mStream); });
            const auto at = std::int64_t(walk.position());
            const auto& d = e.descriptor;
            if (d.getGridPos() < at || d.getBlockPos() < d.getGridPos() || d.getEndPos() < d.getBlockPos()) {
                throw Unreadable{"the positions of its grid '" + d.gridName() + "' are out of order"};
            }
            walk.need(std::uint64_t(d.getEndPos()) - std::uint64_t(at));  // ShortFile: claims past the end
            d.seekToEnd(mStream);
            mEntries.push_back(std::move(e));
        }
    }

    double claimedGridMemory(const Entry& e)
    {
        const auto& d = e.descriptor;
        d.seekToGrid(mStream);
        // The grid's compression flags, metadata and transform type lie before its topology and values.
        LayoutWalker walk(mStream, std::uint64_t(d.getBlockPos()));
        openvdb::GridBase::Ptr probe = openvdb::GridBase::createGrid(d.gridType());
        walkThenRead(mStream, [&] { walk.skip(4); walk.skipMetaMap(); walk.skipString(); }, [&] {
            readGridCompression(mStream);
            probe->readMeta(mStream);
        });
        return claimedMemory(*probe, d);
    }

    std::string mPath;
    std::filebuf mFile;
    std::vector<char> mImage;  ///< the whole file, when it is read so
    std::unique_ptr<ImageStreamBuf> mImageBuf;
    std::istream mStream{nullptr};  ///< reads mImage, else mFile (declared after both: it goes first)
    std::uint64_t mSize = 0;
    openvdb::io::StreamMetadata::Ptr mStreamMeta;
    openvdb::MetaMap::Ptr mMeta;
    std::vector<Entry> mEntries;
};

// Run @a read on a BoundedVdbReader of @a path, translating what a damaged or foreign file throws into a
// FileError naming the file and what to do (a budget refusal stays a ResourceLimit).
template<typename Read>
auto readBounded(const std::string& path, std::size_t imageBytes, Read&& read)
{
    std::uint64_t size = 0;
    const std::string prefix = "'" + path + "' is truncated or not a Snow Buildup frame: ";
    try {
        BoundedVdbReader reader(path, imageBytes);
        size = reader.size();
        return read(reader);
    } catch (const ShortFile& s) {
        if (size == 0) {
            std::error_code ec;
            size = std::uint64_t(std::filesystem::file_size(path, ec));
        }
        throw FileError(prefix + std::to_string(size) + " bytes, its contents claim " +
                        std::to_string(s.claimed) + "; move it away");
    } catch (const Unreadable& u) {
        throw FileError(prefix + u.reason + "; move it away");
    } catch (const std::ios_base::failure&) {
        throw FileError(prefix + "its grids do not read within their " + std::to_string(size) +
                        " bytes; move it away");
    } catch (const FileError&) {
        throw;
    } catch (const ResourceLimit&) {
        throw;
    } catch (const std::bad_alloc&) {
        throw FileError(prefix + "reading it ran out of memory; move it away");
    } catch (const std::exception& e) {
        throw FileError("cannot read '" + path + "': " + e.what() + "; move it away");
    }
}

// The bytes on disk are the bytes meant, and every grid reads back from them (with the same reader a later
// resume uses).
void verifyWritten(const std::string& path, std::size_t size, std::size_t gridCount)
{
    struct stat st{};
    if (::lstat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode) || std::size_t(st.st_size) != size) {
        throw FileError("'" + path + "' did not reach the disk whole (" + std::to_string(st.st_size) + " of " +
                        std::to_string(size) + " bytes); free disk space and try again");
    }
    const std::size_t read = readBounded(path, VdbReadOptions().imageBytes,
                                         [](BoundedVdbReader& reader) { return reader.readEachGrid(); });
    if (read != gridCount) {
        throw FileError("'" + path + "' does not read back with its " + std::to_string(gridCount) + " grids");
    }
}

// The bytes on disk are exactly @a image, the archive meant, and describe its grids (header and grid
// descriptors read with the reader a later resume uses, every grid's positions within the file).
// Stronger than reading the grids back, which cannot tell a changed value from the one meant.
void verifyWrittenImage(const std::string& path, const std::vector<char>& image, std::size_t gridCount)
{
    struct stat st{};
    if (::lstat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode) || std::size_t(st.st_size) != image.size()) {
        throw FileError("'" + path + "' did not reach the disk whole (" + std::to_string(st.st_size) + " of " +
                        std::to_string(image.size()) + " bytes); free disk space and try again");
    }
    const std::size_t imageBytes = std::max(VdbReadOptions().imageBytes, image.size());
    const bool same = readBounded(path, imageBytes, [&](BoundedVdbReader& reader) {
        return reader.holds(image) && reader.gridCount() == gridCount;
    });
    if (!same) throw FileError("'" + path + "' does not read back as written (its bytes differ); check the disk");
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

    const std::string temporary = path + ".tmp" + std::to_string(::getpid());
    int fd = _internal::createExclusive(temporary);
    try {
        // A small archive is made in memory and its bytes compared with the file's; a large one is written
        // as it is made, and its grids read back one at a time (peak memory: a 512^3 frame is 106 MB).
        // Reading back every grid took a third of a small frame's write, on the core the next frame runs on.
        std::vector<char> image;
        std::size_t size = 0;
        if (_internal::archiveFitsInMemory(grids)) {
            image = _internal::writeArchiveImage(fd, grids, fileMeta, path, temporary);
        } else {
            size = _internal::writeArchive(fd, grids, fileMeta, path, temporary);
        }
        if (::fsync(fd) != 0) throw FileError("cannot write '" + temporary + "' to disk: " + _internal::systemReason(errno));
        const int closed = ::close(fd);
        fd = -1;
        if (closed != 0) throw FileError("cannot write '" + temporary + "': " + _internal::systemReason(errno));
        if (!image.empty()) {
            _internal::verifyWrittenImage(temporary, image, grids.size());
        } else {
            _internal::verifyWritten(temporary, size, grids.size());
        }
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

VdbContents readVdb(const std::string& path, const VdbReadOptions& options)
{
    initializeOpenVdb();
    return _internal::readBounded(path, options.imageBytes, [&](_internal::BoundedVdbReader& reader) {
        VdbContents contents;
        contents.grids = reader.readGrids(options.memoryBudgetBytes);
        contents.meta = reader.metadata();
        return contents;
    });
}

openvdb::MetaMap::Ptr readVdbMetadata(const std::string& path)
{
    initializeOpenVdb();
    // The metadata lie at the file's start: through a file buffer, never the whole file.
    return _internal::readBounded(path, 0, [](_internal::BoundedVdbReader& reader) { return reader.metadata(); });
}

} // namespace snow
