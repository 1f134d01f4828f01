# The installable add-on: snow_buildup/ with the snowbuild package (and its native module) inside, zipped
# for Blender's Preferences > Add-ons > Install (3.4) or Get Extensions > Install from Disk (4.2+).
#
# The zip loads on a Linux x86-64 system without Debian's OpenVDB: bundle_libs.py copies every library
# the module needs except glibc, libstdc++ and libgcc_s into snow_buildup/snowbuild/libs/, renamed
# libX -> sb_X in place (their sonames and the DT_NEEDED entries naming them), and gives the module the
# run path $ORIGIN/libs with every copy as a DT_NEEDED entry. Renamed, a same-named library that the host
# process already loaded (an official Blender's libtbb.so.12, another add-on's) is never taken for ours;
# the script's docstring says why the names keep their length and why only the module has a run path.
# blender_tests/test_addon_zip.py loads the unzipped module with the system's copies hidden.
find_program(PATCHELF patchelf REQUIRED)  # Debian's patchelf (scripts/setup.sh installs it)
find_package(Python3 REQUIRED COMPONENTS Interpreter)

# Blender 4.2's extension manifest beside __init__.py, its version from pyproject.toml as every other.
configure_file(blender_manifest.toml.in "${CMAKE_CURRENT_BINARY_DIR}/blender_manifest.toml" @ONLY)

set(_stage "${CMAKE_BINARY_DIR}/addon_stage")
set(_zip "${CMAKE_BINARY_DIR}/snow_buildup-${PROJECT_VERSION}.zip")
set(_engine "${_stage}/snow_buildup/snowbuild")
file(GLOB_RECURSE ADDON_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/snow_buildup/*.py")
add_custom_command(
  OUTPUT "${_zip}"
  COMMAND ${CMAKE_COMMAND} -E rm -rf "${_stage}"
  COMMAND ${CMAKE_COMMAND} -E copy_directory "${CMAKE_CURRENT_SOURCE_DIR}/snow_buildup" "${_stage}/snow_buildup"
  COMMAND ${CMAKE_COMMAND} -E copy_directory "${SNOWBUILD_PYTHON_DIR}/snowbuild" "${_engine}"
  COMMAND ${CMAKE_COMMAND} -E rm -rf "${_stage}/snow_buildup/__pycache__" "${_engine}/__pycache__"
  COMMAND ${CMAKE_COMMAND} -E copy "${CMAKE_CURRENT_BINARY_DIR}/blender_manifest.toml" "${_stage}/snow_buildup/"
  # Patches the staged copy of the module only; build/python keeps the one that uses the system's libraries.
  COMMAND "${Python3_EXECUTABLE}" "${CMAKE_CURRENT_SOURCE_DIR}/bundle_libs.py" --patchelf "${PATCHELF}"
          "${_engine}/$<TARGET_FILE_NAME:_core>" "${_engine}/libs"
  COMMAND ${CMAKE_COMMAND} -E chdir "${_stage}" ${CMAKE_COMMAND} -E tar cf "${_zip}" --format=zip snow_buildup
  # The package's files and the compiled module, not only the snowbuild_python target: a target gives
  # only an order, so the zip would keep a stale copy of the package.
  DEPENDS ${ADDON_SOURCES} ${SNOWBUILD_PY_FILES} _core snowbuild_python
          "${CMAKE_CURRENT_SOURCE_DIR}/bundle_libs.py" "${CMAKE_CURRENT_BINARY_DIR}/blender_manifest.toml"
  COMMENT "Packing the Blender add-on ${_zip}"
)
add_custom_target(addon_zip ALL DEPENDS "${_zip}")
