# CMake package of delaycomp's C library, installed by `make install PREFIX=...` into
# PREFIX/lib/cmake/delaycomp. Use:
#   find_package(delaycomp REQUIRED)                 # CMAKE_PREFIX_PATH=PREFIX
#   target_link_libraries(app PRIVATE delaycomp::delaycomp)          # shared library
#   target_link_libraries(app PRIVATE delaycomp::delaycomp_static)   # static library
# The paths are relative to this file, so an installed tree can be moved.
get_filename_component(_dc_prefix "${CMAKE_CURRENT_LIST_DIR}/../../.." ABSOLUTE)

if(NOT TARGET delaycomp::delaycomp)
  add_library(delaycomp::delaycomp SHARED IMPORTED)
  set_target_properties(delaycomp::delaycomp PROPERTIES
    IMPORTED_LOCATION "${_dc_prefix}/lib/libdelaycomp.so"
    IMPORTED_NO_SONAME TRUE
    INTERFACE_INCLUDE_DIRECTORIES "${_dc_prefix}/include")
endif()

if(NOT TARGET delaycomp::delaycomp_static)
  add_library(delaycomp::delaycomp_static STATIC IMPORTED)
  # the Rust standard library inside the archive needs these from the system
  set_target_properties(delaycomp::delaycomp_static PROPERTIES
    IMPORTED_LOCATION "${_dc_prefix}/lib/libdelaycomp.a"
    INTERFACE_INCLUDE_DIRECTORIES "${_dc_prefix}/include"
    INTERFACE_LINK_LIBRARIES "m;pthread;dl")
endif()

set(delaycomp_FOUND TRUE)
unset(_dc_prefix)
