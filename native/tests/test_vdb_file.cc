#include "TestMeshes.h"

#include "snow/Error.h"
#include "snow/ScanConvert.h"
#include "snow/VdbFile.h"

#include "FileOutBuf.h"
#include "ImageStreamBuf.h"
#include "MemoryOutBuf.h"

#include <openvdb/io/Archive.h>

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <fcntl.h>
#include <unistd.h>
#include <vector>

using namespace snow;

namespace {
/// A unit box scan-converted at @a voxelSize: the grid most of these files hold.
openvdb::FloatGrid::Ptr unitBox(double voxelSize)
{
    ScanOptions o;
    o.voxelSize = voxelSize;
    return scanConvert({test::box({0, 0, 0}, {1, 1, 1})}, o);
}
} // namespace

TEST(VdbFile, RoundTripKeepsGridsAndMetadata)
{
    initializeOpenVdb();
    auto grid = unitBox(0.1);
    const auto path = (std::filesystem::temp_directory_path() / "snow_roundtrip.vdb").string();
    openvdb::MetaMap meta;
    meta.insertMeta("frame", openvdb::Int64Metadata(7));
    writeVdbAtomic(path, {grid}, meta);
    const auto back = readVdb(path);
    ASSERT_EQ(back.grids.size(), 1u);
    EXPECT_EQ(back.grids[0]->getName(), "solid");
    EXPECT_EQ(back.meta->metaValue<int64_t>("frame"), 7);
    EXPECT_EQ(back.meta->metaValue<std::string>("snowbuild_version"), projectVersion());
    auto readGrid = openvdb::gridPtrCast<openvdb::FloatGrid>(back.grids[0]);
    EXPECT_EQ(readGrid->activeVoxelCount(), grid->activeVoxelCount());
    std::filesystem::remove(path);
}

namespace {
struct SeekableArchive : openvdb::io::Archive
{
    void writeTo(std::ostream& os, const openvdb::GridPtrVec& grids) const { write(os, grids, true, openvdb::MetaMap()); }
};

/// Two grids (a box and its copy), the archives of these tests.
openvdb::GridPtrVec twoBoxes()
{
    auto grid = unitBox(0.05);
    auto other = grid->deepCopy();
    other->setName("other");
    return {grid, other};
}

/// The archive of @a grids written into a string stream: the bytes every other way must give.
std::string stringStreamArchive(const openvdb::GridPtrVec& grids)
{
    std::ostringstream expected(std::ios::out | std::ios::binary);
    SeekableArchive().writeTo(expected, grids);
    return expected.str();
}

/// Whether archive @a written is @a expected but for the header's 36-character UUID, new for each
/// archive (after the magic number, the versions and the offsets flag: 21 bytes).
bool sameBytesButUuid(const std::string& written, const std::string& expected)
{
    constexpr std::size_t kUuidAt = 21, kUuidLength = 36;
    return written.size() == expected.size() && written.compare(0, kUuidAt, expected, 0, kUuidAt) == 0 &&
           written.compare(kUuidAt + kUuidLength, std::string::npos, expected, kUuidAt + kUuidLength,
                           std::string::npos) == 0;
}
} // namespace

// The archive OpenVDB writes through FileOutBuf, which seeks back to fill in each grid's offsets, is the
// one it writes into a string stream, byte for byte (its UUID aside): with buffers of 16 bytes (a drain
// every few values, a leaf's buffer written straight out, seeks inside and outside what is buffered)
// and of 1 MB.
TEST(VdbFile, AnArchiveWrittenThroughTheFileBufferIsTheStringStreamsBytes)
{
    initializeOpenVdb();
    const openvdb::GridPtrVec grids = twoBoxes();
    const std::string expected = stringStreamArchive(grids);
    for (const std::size_t bufferBytes : {std::size_t(16), std::size_t(1) << 20}) {
        const auto path = (std::filesystem::temp_directory_path() / "snow_outbuf.vdb").string();
        std::filesystem::remove(path);
        const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL, 0644);
        ASSERT_GE(fd, 0);
        _internal::FileOutBuf buffer(fd, bufferBytes);
        {
            std::ostream os(&buffer);
            SeekableArchive().writeTo(os, grids);
            EXPECT_TRUE(bool(os));
        }
        EXPECT_TRUE(buffer.finish());
        EXPECT_EQ(buffer.error(), 0);
        EXPECT_EQ(std::size_t(buffer.size()), expected.size());
        ::close(fd);
        std::ifstream in(path, std::ios::binary);
        const std::string written((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        EXPECT_TRUE(sameBytesButUuid(written, expected)) << "buffer " << bufferBytes;
        std::filesystem::remove(path);
    }
}

// A small archive is made in memory (MemoryOutBuf, which the writer seeks back in as in a file) before it
// is written: the same bytes as a string stream's, UUID aside.
TEST(VdbFile, AnArchiveMadeInMemoryIsTheStringStreamsBytes)
{
    initializeOpenVdb();
    const openvdb::GridPtrVec grids = twoBoxes();
    _internal::MemoryOutBuf image(16);  // grows from a reserve far below the archive
    {
        std::ostream os(&image);
        SeekableArchive().writeTo(os, grids);
        EXPECT_TRUE(bool(os));
    }
    const std::vector<char> bytes = image.release();
    EXPECT_TRUE(sameBytesButUuid(std::string(bytes.begin(), bytes.end()), stringStreamArchive(grids)));
    EXPECT_TRUE(image.bytes().empty());
}

// Grids taking more memory than an archive made in memory may (32 MB) are written as they are archived
// and read back grid by grid; smaller ones are compared byte for byte. Both read back the same values.
TEST(VdbFile, LargeAndSmallFramesBothWriteAndReadBack)
{
    initializeOpenVdb();
    const auto path = (std::filesystem::temp_directory_path() / "snow_large_small.vdb").string();
    for (const int side : {40, 240}) {  // 0.25 MB and 55 MB of leaves
        auto grid = openvdb::FloatGrid::create(1.0f);
        grid->setName("dense");
        grid->tree().denseFill(openvdb::CoordBBox(openvdb::Coord(0), openvdb::Coord(side - 1)), 0.5f, true);
        grid->tree().setValue(openvdb::Coord(side / 2), -2.0f);
        EXPECT_EQ(grid->memUsage() > (openvdb::Index64(32) << 20), side == 240);  // which way it is written
        writeVdbAtomic(path, {grid}, openvdb::MetaMap());
        const auto back = readVdb(path);
        ASSERT_EQ(back.grids.size(), 1u) << side;
        auto read = openvdb::gridPtrCast<openvdb::FloatGrid>(back.grids[0]);
        EXPECT_EQ(read->activeVoxelCount(), openvdb::Index64(side) * side * side) << side;
        EXPECT_EQ(read->tree().getValue(openvdb::Coord(side / 2)), -2.0f) << side;
        EXPECT_EQ(read->tree().getValue(openvdb::Coord(1)), 0.5f) << side;
    }
    std::filesystem::remove(path);
}

TEST(VdbFile, AFileReadsTheSameWholeInMemoryAsThroughAFileBuffer)
{
    initializeOpenVdb();
    ScanOptions o;
    o.voxelSize = 0.02;
    auto grid = scanConvert({test::box({0, 0, 0}, {1, 1, 1}), test::box({0.3, 0.3, 1}, {0.7, 0.7, 1.5})}, o);
    auto other = grid->deepCopy();
    other->setName("other");
    const auto path = (std::filesystem::temp_directory_path() / "snow_two_ways.vdb").string();
    writeVdbAtomic(path, {grid, other}, openvdb::MetaMap());
    VdbReadOptions streamed;
    streamed.imageBytes = 0;
    const auto inMemory = readVdb(path), fromFile = readVdb(path, streamed);
    ASSERT_EQ(inMemory.grids.size(), 2u);
    ASSERT_EQ(fromFile.grids.size(), 2u);
    for (std::size_t g = 0; g < 2; ++g) {
        const auto a = openvdb::gridPtrCast<openvdb::FloatGrid>(inMemory.grids[g]);
        const auto b = openvdb::gridPtrCast<openvdb::FloatGrid>(fromFile.grids[g]);
        ASSERT_EQ(a->activeVoxelCount(), grid->activeVoxelCount());
        ASSERT_EQ(b->activeVoxelCount(), grid->activeVoxelCount());
        auto accB = b->getConstAccessor(), accGrid = grid->getConstAccessor();
        std::size_t differ = 0;
        for (auto v = a->cbeginValueOn(); v; ++v) {
            differ += *v != accB.getValue(v.getCoord()) || *v != accGrid.getValue(v.getCoord());
        }
        EXPECT_EQ(differ, 0u) << "grid " << g;
    }
    std::filesystem::remove(path);
}

TEST(VdbFile, MissingDirectoryIsAFileError)
{
    EXPECT_THROW(writeVdbAtomic("/nonexistent-dir/x.vdb", {}, openvdb::MetaMap()), FileError);
    EXPECT_THROW(readVdb("/nonexistent-dir/x.vdb"), FileError);
}

namespace {

std::string readBytes(const std::string& path)
{
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
}

void writeBytes(const std::string& path, const std::string& bytes)
{
    std::ofstream(path, std::ios::binary | std::ios::trunc).write(bytes.data(), std::streamsize(bytes.size()));
}

// What readVdb() throws for @a path, or "" when it reads.
template<typename Error>
std::string refusal(const std::string& path, const VdbReadOptions& options = VdbReadOptions())
{
    try {
        readVdb(path, options);
    } catch (const Error& e) {
        return e.what();
    }
    return "";
}

} // namespace

TEST(VdbFile, ACutFileIsRefusedNamingItAtEveryCut)
{
    initializeOpenVdb();
    auto grid = unitBox(0.05);
    const auto dir = std::filesystem::temp_directory_path();
    const auto whole = (dir / "snow_whole.vdb").string(), cut = (dir / "snow_cut.vdb").string();
    openvdb::MetaMap meta;
    meta.insertMeta("frame", openvdb::Int64Metadata(3));
    meta.insertMeta("scene_digest", openvdb::StringMetadata(std::string(64, 'a')));
    writeVdbAtomic(whole, {grid}, meta);
    const std::string bytes = readBytes(whole);
    // Every 97th byte and the last: the header, the file metadata (where OpenVDB alone read garbage
    // lengths and asked for gigabytes), the descriptor, the grid's metadata, topology and values.
    std::vector<std::size_t> cuts;
    for (std::size_t n = 0; n < bytes.size(); n += 97) cuts.push_back(n);
    cuts.push_back(bytes.size() - 1);
    VdbReadOptions streamed;  // read through a file buffer, as files past VdbReadOptions::imageBytes are
    streamed.imageBytes = 0;
    for (const std::size_t n : cuts) {
        writeBytes(cut, bytes.substr(0, n));
        for (const VdbReadOptions& options : {VdbReadOptions(), streamed}) {
            const std::string why = refusal<FileError>(cut, options);
            ASSERT_NE(why.find("'" + cut + "' is truncated or not a Snow Buildup frame: " + std::to_string(n) +
                               " bytes"), std::string::npos) << "cut at " << n << ": " << why;
        }
        EXPECT_THROW(readVdbMetadata(cut), FileError) << "cut at " << n;
    }
    EXPECT_GT(cuts.size(), 100u);
    std::filesystem::remove(cut);
    std::filesystem::remove(whole);
}

TEST(VdbFile, GridsClaimingMoreThanTheBudgetAreRefusedBeforeTheyAreRead)
{
    initializeOpenVdb();
    auto grid = unitBox(0.05);
    const auto path = (std::filesystem::temp_directory_path() / "snow_budget.vdb").string();
    writeVdbAtomic(path, {grid}, openvdb::MetaMap());
    VdbReadOptions tight;
    tight.memoryBudgetBytes = grid->memUsage() / 2;  // the file_mem_bytes statistic OpenVDB wrote
    const std::string why = refusal<ResourceLimit>(path, tight);
    EXPECT_NE(why.find("'" + path + "' is not a Snow Buildup frame that fits in memory: its grids claim about"),
              std::string::npos) << why;
    EXPECT_NE(why.find("over the memory budget of"), std::string::npos) << why;
    EXPECT_EQ(readVdb(path).grids.size(), 1u);  // the default 8 GiB budget reads it
    std::filesystem::remove(path);
}

TEST(VdbFile, AFileThatIsNotAVdbSaysSo)
{
    initializeOpenVdb();
    const auto path = (std::filesystem::temp_directory_path() / "snow_not_a_vdb.vdb").string();
    writeBytes(path, std::string(4096, '\0'));  // a disk that kept the size but not the bytes
    EXPECT_NE(refusal<FileError>(path).find("it is not a VDB file"), std::string::npos);
    EXPECT_NE(refusal<FileError>((std::filesystem::temp_directory_path()).string()).find("not a regular file"),
              std::string::npos);
    std::filesystem::remove(path);
}

TEST(VdbFile, AnImageStreamSeeksTellsAndEndsLikeAFile)
{
    std::vector<char> bytes{'a', 'b', 'c', 'd', 'e'};
    _internal::ImageStreamBuf buf(bytes);
    std::istream in(&buf);
    char c = 0;
    in.seekg(3);
    ASSERT_TRUE(in.get(c));
    EXPECT_EQ(c, 'd');
    EXPECT_EQ(in.tellg(), std::streampos(4));
    in.seekg(-4, std::ios_base::cur);
    EXPECT_EQ(in.tellg(), std::streampos(0));
    in.seekg(-1, std::ios_base::end);
    ASSERT_TRUE(in.get(c));
    EXPECT_EQ(c, 'e');
    char rest[2];
    EXPECT_FALSE(in.read(rest, 2));  // past the end: fails, as a file does
    in.clear();
    in.seekg(6);  // past the end: refused
    EXPECT_TRUE(in.fail());
}
