# The imported target atnet::cholmod: SuiteSparse's CHOLMOD, found by its header and library
# (Debian's SuiteSparse 5 ships no CMake package). Included by the build and by the installed
# atnetConfig.cmake, so a program built on an installed atnet finds CHOLMOD the same way.
if(NOT TARGET atnet::cholmod)
  find_path(ATNET_CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse)
  find_library(ATNET_CHOLMOD_LIBRARY cholmod)
  if(ATNET_CHOLMOD_INCLUDE_DIR AND ATNET_CHOLMOD_LIBRARY)
    add_library(atnet::cholmod UNKNOWN IMPORTED)
    set_target_properties(atnet::cholmod PROPERTIES
      IMPORTED_LOCATION "${ATNET_CHOLMOD_LIBRARY}"
      INTERFACE_INCLUDE_DIRECTORIES "${ATNET_CHOLMOD_INCLUDE_DIR}")
  endif()
endif()
