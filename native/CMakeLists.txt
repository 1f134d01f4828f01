# Debian ships OpenVDB's find module outside CMake's default search path.
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)
find_package(TBB REQUIRED)

# ---- the engine: C++ only, no Python headers ------------------------------------------------------
add_library(snowengine STATIC
  engine/src/AngleOfRepose.cc
  engine/src/Buildup.cc
  engine/src/CollisionField.cc
  engine/src/DepositRounds.cc
  engine/src/DepositRule.cc
  engine/src/Deposit.cc
  engine/src/DepositWrites.cc
  engine/src/DrapedLayer.cc
  engine/src/DrapedLayerStore.cc
  engine/src/DrapedLayerTaper.cc
  engine/src/MaskedReinitializer.cc
  engine/src/PackageTracer.cc
  engine/src/SurfacePath.cc
  engine/src/PressureMultigrid.cc
  engine/src/DualLevelSet.cc
  engine/src/Interrupter.cc
  engine/src/Measure.cc
  engine/src/Mesh.cc
  engine/src/Meshing.cc
  engine/src/ScanConvert.cc
  engine/src/SettingsSchema.cc
  engine/src/Solidify.cc
  engine/src/StickMask.cc
  engine/src/VdbFile.cc
  engine/src/WindField.cc
)
target_include_directories(snowengine PUBLIC engine/include)
target_link_libraries(snowengine PUBLIC OpenVDB::openvdb TBB::tbb)
target_compile_definitions(snowengine PRIVATE SNOWBUILD_VERSION="${PROJECT_VERSION}")
# -fno-semantic-interposition: the engine is built position-independent (for the module), and without
# it GCC may not inline calls between its own functions (WindField::cell() took 12% of a wind solve).
target_compile_options(snowengine PRIVATE -Wall -Wextra -fno-semantic-interposition)

# ---- the Python module: one thin binding file ------------------------------------------------------
# Blender and the tests use Debian's /usr/bin/python3 (3.11); a pyenv python3 on PATH must not win.
if(NOT Python3_EXECUTABLE)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)

# NO_EXTRAS: no LTO, which triples link time for no measurable gain in a binding layer.
pybind11_add_module(_core NO_EXTRAS bindings/module.cc)
target_link_libraries(_core PRIVATE snowengine)
# OpenVDB's template statics (tree type names, registries) must resolve to one copy across libopenvdb
# and this module; pybind11's default hidden visibility splits them and openvdb::initialize() crashes.
set_target_properties(_core PROPERTIES
  LIBRARY_OUTPUT_DIRECTORY "${SNOWBUILD_PYTHON_DIR}/snowbuild"
  CXX_VISIBILITY_PRESET default
  VISIBILITY_INLINES_HIDDEN OFF)

file(GLOB SNOWBUILD_PY_SOURCES CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/snowbuild/*.py" "${CMAKE_CURRENT_SOURCE_DIR}/snowbuild/*.pyi")
set(_copied "")
foreach(src ${SNOWBUILD_PY_SOURCES})
  get_filename_component(name "${src}" NAME)
  set(dst "${SNOWBUILD_PYTHON_DIR}/snowbuild/${name}")
  add_custom_command(OUTPUT "${dst}" COMMAND ${CMAKE_COMMAND} -E copy "${src}" "${dst}" DEPENDS "${src}")
  list(APPEND _copied "${dst}")
endforeach()
file(WRITE "${SNOWBUILD_PYTHON_DIR}/snowbuild/py.typed" "")
add_custom_target(snowbuild_python ALL DEPENDS ${_copied} _core)

# The package directory holds only copies of today's sources: a module since removed or moved out of
# native/snowbuild (as the benchmarks were, to bench/) must not linger there, importable, and ship in the
# add-on zip. The glob above re-runs this configure step whenever the set of sources changes.
file(GLOB _present "${SNOWBUILD_PYTHON_DIR}/snowbuild/*.py" "${SNOWBUILD_PYTHON_DIR}/snowbuild/*.pyi")
foreach(dst ${_present})
  if(NOT dst IN_LIST _copied)
    get_filename_component(stem "${dst}" NAME_WE)
    file(GLOB _cached "${SNOWBUILD_PYTHON_DIR}/snowbuild/__pycache__/${stem}.*.pyc")
    message(STATUS "snowbuild: removing ${dst}, no longer a source")
    file(REMOVE "${dst}" ${_cached})
  endif()
endforeach()
# For the add-on zip (addon/CMakeLists.txt): the file list, rewritten only when it changes, so that adding
# or removing a module re-packs the zip; and the copies themselves, so that editing one does.
string(REPLACE ";" "\n" _listing "${_copied}")
file(CONFIGURE OUTPUT "${CMAKE_CURRENT_BINARY_DIR}/snowbuild_files.txt" CONTENT "${_listing}\n" @ONLY)
set(SNOWBUILD_PY_FILES "${CMAKE_CURRENT_BINARY_DIR}/snowbuild_files.txt" ${_copied} PARENT_SCOPE)

if(SNOWBUILD_TESTS)
  add_subdirectory(tests)
endif()
if(SNOWBUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
