#include "TestMeshes.h"

#include "snow/Error.h"
#include "snow/ScanConvert.h"
#include "snow/VdbFile.h"

#include <gtest/gtest.h>

#include <filesystem>

using namespace snow;

TEST(VdbFile, RoundTripKeepsGridsAndMetadata)
{
    initializeOpenVdb();
    ScanOptions o;
    o.voxelSize = 0.1;
    auto grid = scanConvert({test::box({0, 0, 0}, {1, 1, 1})}, o);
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

TEST(VdbFile, MissingDirectoryIsAFileError)
{
    EXPECT_THROW(writeVdbAtomic("/nonexistent-dir/x.vdb", {}, openvdb::MetaMap()), FileError);
    EXPECT_THROW(readVdb("/nonexistent-dir/x.vdb"), FileError);
}
