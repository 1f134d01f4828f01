find_package(GTest REQUIRED)
include(GoogleTest)
add_executable(snowengine_tests
  test_buildup.cc
  test_collision_field.cc
  test_deposit.cc
  test_frame_backup.cc
  test_package_tracer.cc
  test_mesh.cc
  test_scan_convert.cc
  test_stick_mask.cc
  test_vdb_file.cc
  test_wind_field.cc
)
target_link_libraries(snowengine_tests PRIVATE snowengine GTest::gtest_main)
# The engine's internal headers (engine/src), so each engine concept is tested on its own.
target_include_directories(snowengine_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../engine/src)
gtest_discover_tests(snowengine_tests DISCOVERY_TIMEOUT 60)
