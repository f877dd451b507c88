cmake_minimum_required(VERSION 3.25)
project(gpmpc VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Gaussian-process model predictive control with exact moments, solved by iterated LPV-MPC")

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(GPMPC_NATIVE "Compile for the host CPU (-march=native); users must then use the same flag" OFF)
option(GPMPC_BUILD_TESTS "Build the unit tests" ${PROJECT_IS_TOP_LEVEL})
option(GPMPC_BUILD_BENCHMARKS "Build the Google benchmarks" ${PROJECT_IS_TOP_LEVEL})
option(GPMPC_BUILD_EXAMPLES "Build the examples" ${PROJECT_IS_TOP_LEVEL})
option(GPMPC_BUILD_FUZZERS "Build the libFuzzer targets of fuzz/ (clang only; the fuzz preset)" OFF)
option(GPMPC_TEST_DOWNSTREAM
       "Add the test downstream_find_package (install, then build user projects against the prefix)" ON)
option(GPMPC_CHECK_HEADERS "With the tests, compile every public header on its own" ON)
option(GPMPC_CHECK_DOCS "With the tests, build the API reference (target docs) without a warning"
       ON)

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(Boost 1.74 REQUIRED)  # header-only Boost.Math: the normal quantile of (21)
find_path(LBFGSPP_INCLUDE_DIR LBFGSB.h REQUIRED DOC "LBFGSpp (Debian: liblbfgspp-dev)")
# OpenBLAS's LAPACK factorises the N×N Gram matrices of training (12× Eigen's speed at N = 2000).
set(BLA_VENDOR OpenBLAS)
find_package(LAPACK REQUIRED)
# The background thread of TransitionLearner's hyperparameter re-training.
find_package(Threads REQUIRED)

option(BUILD_SHARED_LIBS "Build libgpmpc as a shared library" ON)

# ---------------------------------------------------------------------------------------------
# The library: templates in include/; training, file I/O, LPV-MPC, the NLP derivatives (its
# AD instantiations, compiled once) and the QP layer in src/, each src/X.cpp defining what
# include/gpmpc/X.hpp declares.
# The QP layer without SuiteSparse; the fuzz build compiles it as well (fuzz/CMakeLists.txt).
set(GPMPC_QP_SOURCES
  src/qp/cholmod/model.cpp
  src/qp/common.cpp
  src/qp/condensing.cpp
  src/qp/dense/model.cpp
  src/qp/dense/solver.cpp
  src/qp/dense/stage_solver.cpp
  src/qp/detail/dual_active_set.cpp
  src/qp/multiple_shooting.cpp
  src/qp/qp_file.cpp
  src/qp/rate_limits.cpp
  src/qp/soft_lifting.cpp
  src/qp/sparse/model.cpp
  src/qp/sparse/solver.cpp
  src/qp/sparse/stage_solver.cpp
  src/qp/stage_qp.cpp
)
list(TRANSFORM GPMPC_QP_SOURCES PREPEND ${PROJECT_SOURCE_DIR}/)
add_library(gpmpc
  src/gp/training.cpp
  src/gp/sparse_gp.cpp
  src/gp/sparse_training.cpp
  src/gp/dictionary.cpp
  src/gp/fit.cpp
  src/gp/model_file.cpp
  src/model/transition_learner.cpp
  src/mpc/lpv_mpc.cpp
  src/mpc/lpv/input_limiter.cpp
  src/mpc/lpv/merit.cpp
  src/mpc/lpv/qp_builder.cpp
  src/mpc/lpv/scheduling.cpp
  src/mpc/nlp.cpp
  src/sim/closed_loop.cpp
  ${GPMPC_QP_SOURCES}
)
add_library(gpmpc::gpmpc ALIAS gpmpc)
target_compile_features(gpmpc PUBLIC cxx_std_17)
configure_file(cmake/version.hpp.in ${PROJECT_BINARY_DIR}/include/gpmpc/version.hpp @ONLY)
target_include_directories(gpmpc PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# Header-only private dependencies stay out of the exported link interface. Threads is public:
# the ThreadPool of the public headers (gpmpc/parallel/thread_pool.hpp) starts std::threads.
target_link_libraries(gpmpc PUBLIC Eigen3::Eigen Boost::headers Threads::Threads
  PRIVATE $<BUILD_INTERFACE:nlohmann_json::nlohmann_json> LAPACK::LAPACK)
target_include_directories(gpmpc SYSTEM PRIVATE ${LBFGSPP_INCLUDE_DIR})
# A library and its users must agree on Eigen's alignment, whatever -march each one uses.
target_compile_definitions(gpmpc PUBLIC EIGEN_MAX_ALIGN_BYTES=32)
set_target_properties(gpmpc PROPERTIES POSITION_INDEPENDENT_CODE ON EXPORT_NAME gpmpc)
if(GPMPC_NATIVE)
  target_compile_options(gpmpc PUBLIC -march=native)
endif()

# Warnings for our own targets only.
add_library(gpmpc_warnings INTERFACE)
target_compile_options(gpmpc_warnings INTERFACE -Wall -Wextra -Wpedantic)
target_link_libraries(gpmpc PRIVATE $<BUILD_INTERFACE:gpmpc_warnings>)

# ---------------------------------------------------------------------------------------------
# The NMPC reference (22) with Ipopt: a compiled library so that users need no Ipopt headers.
# Optional: without Ipopt everything else (GPs, moments, LPV-MPC, QP solvers, the CLI) builds.
find_package(PkgConfig)
if(PkgConfig_FOUND)
  pkg_check_modules(IPOPT QUIET IMPORTED_TARGET ipopt)
endif()
option(GPMPC_WITH_IPOPT
  "Build the Ipopt NMPC reference (library gpmpc::ipopt, package component ipopt)" ${IPOPT_FOUND})
if(GPMPC_WITH_IPOPT AND NOT IPOPT_FOUND)
  message(FATAL_ERROR "GPMPC_WITH_IPOPT is ON but pkg-config finds no Ipopt (ipopt.pc; Debian: "
    "coinor-libipopt-dev). Install it, or configure with -DGPMPC_WITH_IPOPT=OFF to build "
    "gpmpc without the NMPC reference.")
endif()
message(STATUS "gpmpc: Ipopt NMPC reference (GPMPC_WITH_IPOPT): ${GPMPC_WITH_IPOPT}")
if(GPMPC_WITH_IPOPT)
  add_library(gpmpc_ipopt src/mpc/nmpc.cpp)
  add_library(gpmpc::ipopt ALIAS gpmpc_ipopt)
  target_link_libraries(gpmpc_ipopt PUBLIC gpmpc PRIVATE PkgConfig::IPOPT gpmpc_warnings)
  set_target_properties(gpmpc_ipopt PROPERTIES EXPORT_NAME ipopt POSITION_INDEPENDENT_CODE ON
    INSTALL_RPATH "$ORIGIN")
endif()

# ---------------------------------------------------------------------------------------------
# The dual active-set solver for general sparse QPs, H factorised by SuiteSparse's CHOLMOD, and
# the MultipleShootingSolver on it: a library of its own so that users need no SuiteSparse
# headers. Optional, as Ipopt: without CHOLMOD everything else builds (the CLI then offers the
# dense and Riccati solvers only).
list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)
find_package(CHOLMOD QUIET)
option(GPMPC_WITH_CHOLMOD
  "Build the sparse QP solver on CHOLMOD (library gpmpc::cholmod, package component cholmod)"
  ${CHOLMOD_FOUND})
if(GPMPC_WITH_CHOLMOD AND NOT CHOLMOD_FOUND)
  message(FATAL_ERROR "GPMPC_WITH_CHOLMOD is ON but CHOLMOD was not found (cholmod.h, "
    "libcholmod; Debian: libsuitesparse-dev). Install it, or configure with "
    "-DGPMPC_WITH_CHOLMOD=OFF to build gpmpc without the sparse QP solver.")
endif()
message(STATUS "gpmpc: CHOLMOD sparse QP solver (GPMPC_WITH_CHOLMOD): ${GPMPC_WITH_CHOLMOD}")
if(GPMPC_WITH_CHOLMOD)
  add_library(gpmpc_cholmod src/qp/cholmod/solver.cpp src/qp/cholmod/stage_solver.cpp)
  add_library(gpmpc::cholmod ALIAS gpmpc_cholmod)
  target_link_libraries(gpmpc_cholmod PUBLIC gpmpc PRIVATE CHOLMOD::CHOLMOD gpmpc_warnings)
  set_target_properties(gpmpc_cholmod PROPERTIES EXPORT_NAME cholmod POSITION_INDEPENDENT_CODE ON
    INSTALL_RPATH "$ORIGIN")
endif()

# ---------------------------------------------------------------------------------------------
# The command-line tool.
find_package(CLI11 REQUIRED)
add_executable(gpmpc_cli src/cli/main.cpp src/cli/csv.cpp src/cli/fit.cpp src/cli/qp_solve.cpp)
# Installed binaries find the installed libgpmpc next to them, wherever the prefix is.
set_target_properties(gpmpc_cli PROPERTIES OUTPUT_NAME gpmpc
  INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
target_link_libraries(gpmpc_cli PRIVATE gpmpc nlohmann_json::nlohmann_json CLI11::CLI11 gpmpc_warnings)
if(GPMPC_WITH_CHOLMOD)
  target_link_libraries(gpmpc_cli PRIVATE gpmpc_cholmod)
  target_compile_definitions(gpmpc_cli PRIVATE GPMPC_WITH_CHOLMOD)
endif()

# ---------------------------------------------------------------------------------------------
# The Python package (python/, docs/python.md): built when pybind11 is found. Debian's
# interpreter first: numpy, scikit-learn and pytest are installed for it, not for a python3
# that may come first on PATH (pyenv, conda).
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python interpreter of the gpmpc module")
endif()
find_package(Python 3.8 COMPONENTS Interpreter Development.Module)
if(Python_FOUND)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 2.6 CONFIG QUIET)
endif()
option(GPMPC_BUILD_PYTHON "Build the Python package gpmpc (pybind11; Debian: pybind11-dev)"
       ${pybind11_FOUND})
if(GPMPC_BUILD_PYTHON AND NOT pybind11_FOUND)
  message(FATAL_ERROR "GPMPC_BUILD_PYTHON is ON but pybind11 (with Python ${Python_VERSION}) is "
    "not found (Debian: pybind11-dev python3-dev). Install it, or configure with "
    "-DGPMPC_BUILD_PYTHON=OFF.")
endif()
set(GPMPC_PYTHON_INSTALL_DIR
    "lib/python${Python_VERSION_MAJOR}.${Python_VERSION_MINOR}/site-packages" CACHE STRING
    "Where the package gpmpc is installed, relative to the prefix (add it to PYTHONPATH)")
message(STATUS "gpmpc: Python package (GPMPC_BUILD_PYTHON): ${GPMPC_BUILD_PYTHON}")

# ---------------------------------------------------------------------------------------------
# Installation, the CMake package (components: ipopt) and the pkg-config files.
set(GPMPC_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/gpmpc)
set(GPMPC_INSTALLED_LIBRARIES gpmpc)
if(GPMPC_WITH_IPOPT)
  list(APPEND GPMPC_INSTALLED_LIBRARIES gpmpc_ipopt)
endif()
if(GPMPC_WITH_CHOLMOD)
  list(APPEND GPMPC_INSTALLED_LIBRARIES gpmpc_cholmod)
endif()
install(TARGETS ${GPMPC_INSTALLED_LIBRARIES} EXPORT gpmpcTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS gpmpc_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# The NMPC headers declare what only libgpmpc_ipopt defines: installed with it, or not at all.
# So does the CHOLMOD solver's header with libgpmpc_cholmod.
set(GPMPC_OPTIONAL_HEADERS "")
if(NOT GPMPC_WITH_IPOPT)
  list(APPEND GPMPC_OPTIONAL_HEADERS mpc/nmpc.hpp sim/nmpc_controller_adapter.hpp)
endif()
if(NOT GPMPC_WITH_CHOLMOD)
  list(APPEND GPMPC_OPTIONAL_HEADERS qp/cholmod/solver.hpp qp/cholmod/stage_solver.hpp)
endif()
set(excluded "")
foreach(header IN LISTS GPMPC_OPTIONAL_HEADERS)
  list(APPEND excluded PATTERN ${header} EXCLUDE)  # PATTERN matches the end of the path
endforeach()
install(DIRECTORY include/gpmpc DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} ${excluded})
install(FILES ${PROJECT_BINARY_DIR}/include/gpmpc/version.hpp
  DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/gpmpc)
install(EXPORT gpmpcTargets NAMESPACE gpmpc:: DESTINATION ${GPMPC_CMAKE_DIR})
configure_package_config_file(cmake/gpmpcConfig.cmake.in
  ${PROJECT_BINARY_DIR}/gpmpcConfig.cmake INSTALL_DESTINATION ${GPMPC_CMAKE_DIR})
# Until 1.0 a minor release may break the API: 0.1 users accept 0.1.x only.
if(PROJECT_VERSION_MAJOR EQUAL 0)
  set(GPMPC_VERSION_COMPATIBILITY SameMinorVersion)
else()
  set(GPMPC_VERSION_COMPATIBILITY SameMajorVersion)
endif()
write_basic_package_version_file(${PROJECT_BINARY_DIR}/gpmpcConfigVersion.cmake
  COMPATIBILITY ${GPMPC_VERSION_COMPATIBILITY})
install(FILES ${PROJECT_BINARY_DIR}/gpmpcConfig.cmake ${PROJECT_BINARY_DIR}/gpmpcConfigVersion.cmake
  DESTINATION ${GPMPC_CMAKE_DIR})
# A static libgpmpc_cholmod needs CHOLMOD at the user's link: the package finds it with the same
# module.
install(FILES cmake/FindCHOLMOD.cmake DESTINATION ${GPMPC_CMAKE_DIR})
include(cmake/pkg-config.cmake)

# ---------------------------------------------------------------------------------------------
# The API reference: Doxygen on the public headers (cmake/Doxyfile.in), written to
# docs/html/index.html of the build directory. Any warning fails it (GPMPC_CHECK_DOCS runs it
# as a test).
find_program(GPMPC_DOXYGEN doxygen DOC "Doxygen, for the target docs (Debian: doxygen)")
configure_file(cmake/Doxyfile.in ${PROJECT_BINARY_DIR}/Doxyfile @ONLY)
if(GPMPC_DOXYGEN)
  add_custom_target(docs COMMAND ${GPMPC_DOXYGEN} ${PROJECT_BINARY_DIR}/Doxyfile
    WORKING_DIRECTORY ${PROJECT_BINARY_DIR}
    COMMENT "API reference: ${PROJECT_BINARY_DIR}/docs/html/index.html" VERBATIM)
else()
  add_custom_target(docs
    COMMAND ${CMAKE_COMMAND} -E echo "docs: doxygen not found (scripts/install-deps.sh installs it)"
    COMMAND ${CMAKE_COMMAND} -E false VERBATIM)
endif()

# ---------------------------------------------------------------------------------------------
if(GPMPC_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(GPMPC_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
if(GPMPC_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(GPMPC_BUILD_PYTHON)
  add_subdirectory(python)  # after the examples: its tests run the Van der Pol program
endif()
if(GPMPC_BUILD_FUZZERS)
  enable_testing()
  add_subdirectory(fuzz)
endif()
