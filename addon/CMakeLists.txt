# The installable add-on: snow_buildup/ with the snowbuild package (and its native module) inside, zipped
# for Blender's Preferences > Add-ons > Install.
set(_stage "${CMAKE_BINARY_DIR}/addon_stage")
set(_zip "${CMAKE_BINARY_DIR}/snow_buildup-${PROJECT_VERSION}.zip")
file(GLOB_RECURSE ADDON_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/snow_buildup/*.py")
add_custom_command(
  OUTPUT "${_zip}"
  COMMAND ${CMAKE_COMMAND} -E rm -rf "${_stage}"
  COMMAND ${CMAKE_COMMAND} -E copy_directory "${CMAKE_CURRENT_SOURCE_DIR}/snow_buildup" "${_stage}/snow_buildup"
  COMMAND ${CMAKE_COMMAND} -E copy_directory "${SNOWBUILD_PYTHON_DIR}/snowbuild" "${_stage}/snow_buildup/snowbuild"
  COMMAND ${CMAKE_COMMAND} -E rm -rf "${_stage}/snow_buildup/__pycache__" "${_stage}/snow_buildup/snowbuild/__pycache__"
  COMMAND ${CMAKE_COMMAND} -E chdir "${_stage}" ${CMAKE_COMMAND} -E tar cf "${_zip}" --format=zip snow_buildup
  # The package's files and the compiled module, not only the snowbuild_python target: a target gives
  # only an order, so the zip would keep a stale copy of the package.
  DEPENDS ${ADDON_SOURCES} ${SNOWBUILD_PY_FILES} _core snowbuild_python
  COMMENT "Packing the Blender add-on ${_zip}"
)
add_custom_target(addon_zip ALL DEPENDS "${_zip}")
