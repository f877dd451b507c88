# FindCHOLMOD: SuiteSparse's sparse Cholesky factorisation, for distributions whose SuiteSparse
# ships no CMake package (Debian's SuiteSparse 5: libsuitesparse-dev, headers under
# include/suitesparse/).
#
# Defines the imported target CHOLMOD::CHOLMOD and CHOLMOD_FOUND, CHOLMOD_VERSION,
# CHOLMOD_INCLUDE_DIR, CHOLMOD_LIBRARY, CHOLMOD_CONFIG_LIBRARY (libsuitesparseconfig, which
# cholmod.h's SuiteSparse_config.h declares and a static link needs explicitly).
include(FindPackageHandleStandardArgs)

find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse
          DOC "Directory of cholmod.h (Debian: /usr/include/suitesparse)")
find_library(CHOLMOD_LIBRARY NAMES cholmod DOC "libcholmod")
find_library(CHOLMOD_CONFIG_LIBRARY NAMES suitesparseconfig DOC "libsuitesparseconfig")

if(CHOLMOD_INCLUDE_DIR AND EXISTS "${CHOLMOD_INCLUDE_DIR}/cholmod_core.h")
  file(STRINGS "${CHOLMOD_INCLUDE_DIR}/cholmod_core.h" _cholmod_version_lines
       REGEX "#define CHOLMOD_(MAIN|SUB|SUBSUB)_VERSION")
  foreach(_part MAIN SUB SUBSUB)
    string(REGEX REPLACE ".*#define CHOLMOD_${_part}_VERSION[ \t]+([0-9]+).*" "\\1"
           _cholmod_${_part} "${_cholmod_version_lines}")
  endforeach()
  set(CHOLMOD_VERSION "${_cholmod_MAIN}.${_cholmod_SUB}.${_cholmod_SUBSUB}")
  unset(_cholmod_version_lines)
  unset(_part)
endif()

find_package_handle_standard_args(CHOLMOD
  REQUIRED_VARS CHOLMOD_LIBRARY CHOLMOD_CONFIG_LIBRARY CHOLMOD_INCLUDE_DIR
  VERSION_VAR CHOLMOD_VERSION)

if(CHOLMOD_FOUND AND NOT TARGET CHOLMOD::CHOLMOD)
  add_library(CHOLMOD::CHOLMOD UNKNOWN IMPORTED)
  set_target_properties(CHOLMOD::CHOLMOD PROPERTIES
    IMPORTED_LOCATION "${CHOLMOD_LIBRARY}"
    INTERFACE_INCLUDE_DIRECTORIES "${CHOLMOD_INCLUDE_DIR}"
    INTERFACE_LINK_LIBRARIES "${CHOLMOD_CONFIG_LIBRARY}")
endif()
mark_as_advanced(CHOLMOD_INCLUDE_DIR CHOLMOD_LIBRARY CHOLMOD_CONFIG_LIBRARY)
