find_package(GTest REQUIRED)
include(GoogleTest)

# Test-support code (random models, matrix matchers) shared by the tests and the benchmarks.
add_library(gpmpc_test_support INTERFACE)
target_include_directories(gpmpc_test_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(gpmpc_test_support INTERFACE gpmpc::gpmpc)

# Counts heap allocations for the no-allocation tests (replaces the global allocators).
add_library(gpmpc_allocation_counter OBJECT support/allocation_counter.cpp)
target_include_directories(gpmpc_allocation_counter PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})

# One executable per component; `heavy` tests are labelled and left out of the default presets.
function(gpmpc_add_test name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE gpmpc_test_support gpmpc_warnings GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900 ${ARGN})
endfunction()

gpmpc_add_test(gp_output_test)
gpmpc_add_test(training_test)
gpmpc_add_test(sparse_training_test)
gpmpc_add_test(fit_test)
gpmpc_add_test(dictionary_test)
gpmpc_add_test(moments_test)
target_link_libraries(moments_test PRIVATE gpmpc_allocation_counter)
gpmpc_add_test(moments_simd_test)
target_link_libraries(moments_simd_test PRIVATE gpmpc_allocation_counter)
gpmpc_add_test(moments_threads_test)
gpmpc_add_test(sparse_output_test)
target_link_libraries(sparse_output_test PRIVATE gpmpc_allocation_counter)
gpmpc_add_test(online_test)
target_link_libraries(online_test PRIVATE gpmpc_allocation_counter)
gpmpc_add_test(online_loop_test)
target_link_libraries(online_loop_test PRIVATE gpmpc_allocation_counter)
gpmpc_add_test(propagation_test)
target_link_libraries(propagation_test PRIVATE gpmpc_allocation_counter)
gpmpc_add_test(problem_test)
gpmpc_add_test(nlp_test)
gpmpc_add_test(lpv_test)
gpmpc_add_test(lpv_parts_test)
target_link_libraries(lpv_test PRIVATE gpmpc_allocation_counter)
gpmpc_add_test(model_file_test)
gpmpc_add_test(cli_test)
target_link_libraries(model_file_test PRIVATE nlohmann_json::nlohmann_json)
target_link_libraries(cli_test PRIVATE nlohmann_json::nlohmann_json)
target_compile_definitions(cli_test PRIVATE GPMPC_CLI_PATH="$<TARGET_FILE:gpmpc_cli>")
add_dependencies(cli_test gpmpc_cli)
if(GPMPC_WITH_CHOLMOD)
  target_compile_definitions(cli_test PRIVATE GPMPC_CLI_HAS_SPARSE)
endif()

# The C++ sources are formatted with clang-format-14 and the tree's .clang-format.
add_test(NAME clang_format COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-format.sh)

# scripts/import_sklearn.py against scikit-learn's own predictions, through the CLI. The Debian
# interpreter first: python3-sklearn (scripts/install-deps.sh) is installed for it, not for a
# python3 that may come first on PATH. Skipped (exit 77) where scikit-learn is missing.
find_program(GPMPC_PYTHON3 NAMES python3 HINTS /usr/bin
             DOC "Python 3 interpreter of the scikit-learn import test")
if(GPMPC_PYTHON3)
  add_test(NAME sklearn_import
    COMMAND ${GPMPC_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/sklearn_import_test.py
      --cli $<TARGET_FILE:gpmpc_cli>
      --importer ${PROJECT_SOURCE_DIR}/scripts/import_sklearn.py
      --workdir ${CMAKE_CURRENT_BINARY_DIR}/sklearn_import)
  set_tests_properties(sklearn_import PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
endif()

# Every public header compiles on its own (GPMPC_CHECK_HEADERS).
if(GPMPC_CHECK_HEADERS)
  file(GLOB_RECURSE GPMPC_PUBLIC_HEADERS RELATIVE ${PROJECT_SOURCE_DIR}/include
       CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/include/gpmpc/*.hpp)
  set(header_sources "")
  foreach(header IN LISTS GPMPC_PUBLIC_HEADERS)
    string(MAKE_C_IDENTIFIER ${header} stem)
    set(source ${CMAKE_CURRENT_BINARY_DIR}/headers/${stem}.cpp)
    file(CONFIGURE OUTPUT ${source} CONTENT "#include <${header}>\n")
    list(APPEND header_sources ${source})
  endforeach()
  add_library(gpmpc_header_check OBJECT ${header_sources})
  target_link_libraries(gpmpc_header_check PRIVATE gpmpc::gpmpc gpmpc_warnings)
  target_compile_options(gpmpc_header_check PRIVATE -Werror)
endif()

# The API reference builds and Doxygen has nothing to say: every public name is documented
# (GPMPC_CHECK_DOCS).
if(GPMPC_CHECK_DOCS)
  add_test(NAME api_reference COMMAND ${CMAKE_COMMAND} --build ${PROJECT_BINARY_DIR} --target docs)
  set_tests_properties(api_reference PROPERTIES TIMEOUT 300)
endif()

# Install into a temporary prefix, then, against it: a user project that uses find_package
# (with COMPONENTS ipopt when built with Ipopt), requests that must fail to configure with a
# message (a component that does not exist or was not built, incompatible versions), and a
# program built with pkg-config only. See docs/install.md. GPMPC_TEST_DOWNSTREAM=OFF leaves it
# out: the asan preset does, since what it checks (packaging) does not depend on the sanitizers
# and the release workflow runs it.
if(GPMPC_TEST_DOWNSTREAM)
  add_test(NAME downstream_find_package
    COMMAND ${CMAKE_COMMAND}
      -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DBINARY_DIR=${PROJECT_BINARY_DIR}
      -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/downstream -DLIBDIR=${CMAKE_INSTALL_LIBDIR}
      -DCXX_COMPILER=${CMAKE_CXX_COMPILER} -DCXX_LAUNCHER=${CMAKE_CXX_COMPILER_LAUNCHER}
      -DCXX_FLAGS=${CMAKE_CXX_FLAGS} -DLINKER_FLAGS=${CMAKE_EXE_LINKER_FLAGS}
      -DBUILD_TYPE=${CMAKE_BUILD_TYPE} -DWITH_IPOPT=${GPMPC_WITH_IPOPT}
      -DWITH_CHOLMOD=${GPMPC_WITH_CHOLMOD}
      -DVERSION=${PROJECT_VERSION}
      "-DPYTHON=$<$<BOOL:${GPMPC_BUILD_PYTHON}>:${Python_EXECUTABLE}>"
      -DPYTHON_DIR=${GPMPC_PYTHON_INSTALL_DIR}
      -P ${CMAKE_CURRENT_SOURCE_DIR}/downstream/run_downstream.cmake)
  set_tests_properties(downstream_find_package PROPERTIES TIMEOUT 900)
endif()

gpmpc_add_test(qp_test)
target_link_libraries(qp_test PRIVATE gpmpc_allocation_counter)
gpmpc_add_test(sim_test)
gpmpc_add_test(qp_sparse_test)
gpmpc_add_test(stage_qp_solver_test)
target_link_libraries(stage_qp_solver_test PRIVATE gpmpc_allocation_counter)
gpmpc_add_test(qp_file_test)
if(GPMPC_WITH_CHOLMOD)
  gpmpc_add_test(qp_cholmod_test)
  target_link_libraries(qp_cholmod_test PRIVATE gpmpc::cholmod gpmpc_allocation_counter)
  # Input-rate limits from MpcProblem through LpvMpc to the condensing and multiple-shooting
  # solvers (the latter needs CHOLMOD, and the test compares the two).
  gpmpc_add_test(rate_limits_test)
  target_link_libraries(rate_limits_test PRIVATE gpmpc::cholmod)
  if(GPMPC_WITH_IPOPT)
    target_link_libraries(rate_limits_test PRIVATE gpmpc::ipopt)
    target_compile_definitions(rate_limits_test PRIVATE GPMPC_WITH_IPOPT)
  endif()
endif()
gpmpc_add_test(residual_data_test)
target_link_libraries(residual_data_test PRIVATE gpmpc_allocation_counter)
gpmpc_add_test(lqr_test)
# The whole real-time path (moments, propagation, warm QP solves, LPV steps) without allocation.
gpmpc_add_test(realtime_allocation_test)
target_link_libraries(realtime_allocation_test PRIVATE gpmpc_allocation_counter)
if(GPMPC_WITH_CHOLMOD)
  target_link_libraries(realtime_allocation_test PRIVATE gpmpc::cholmod)
  target_compile_definitions(realtime_allocation_test PRIVATE GPMPC_WITH_CHOLMOD)
endif()

# What needs Ipopt (GPMPC_WITH_IPOPT): the NMPC reference, LPV-MPC and the closed-loop runner
# compared with it, and the bundled QP solvers against Ipopt on the same problems.
if(GPMPC_WITH_IPOPT)
  gpmpc_add_test(nmpc_test)
  target_link_libraries(nmpc_test PRIVATE gpmpc::ipopt)
  gpmpc_add_test(lpv_nmpc_test)
  target_link_libraries(lpv_nmpc_test PRIVATE gpmpc::ipopt)
  gpmpc_add_test(sim_nmpc_test)
  target_link_libraries(sim_nmpc_test PRIVATE gpmpc::ipopt)
  gpmpc_add_test(qp_ipopt_test)
  target_link_libraries(qp_ipopt_test PRIVATE PkgConfig::IPOPT)
  if(GPMPC_WITH_CHOLMOD)
    target_link_libraries(qp_ipopt_test PRIVATE gpmpc::cholmod)
    target_compile_definitions(qp_ipopt_test PRIVATE GPMPC_WITH_CHOLMOD)
  endif()
endif()
