# The Van der Pol example: a library with the setup (shared by the program and its test), the
# program, the plotting script, and the tests.
add_library(gpmpc_vanderpol STATIC vanderpol.cpp)
target_include_directories(gpmpc_vanderpol PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(gpmpc_vanderpol PUBLIC gpmpc_example_common gpmpc::ipopt
                      PRIVATE gpmpc_warnings)

add_executable(vanderpol main.cpp)
target_link_libraries(vanderpol PRIVATE gpmpc_vanderpol CLI11::CLI11 gpmpc_warnings)
target_compile_definitions(vanderpol PRIVATE
  GPMPC_VANDERPOL_PLOT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/plot.py")

if(GPMPC_BUILD_TESTS)
  add_executable(vanderpol_test vanderpol_test.cpp)
  target_link_libraries(vanderpol_test PRIVATE gpmpc_vanderpol gpmpc_warnings GTest::gtest_main)
  gtest_discover_tests(vanderpol_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
  # Fault injection in shortened closed loops (docs/reliability.md).
  add_executable(vanderpol_fault_test vanderpol_fault_test.cpp)
  target_link_libraries(vanderpol_fault_test PRIVATE gpmpc_vanderpol gpmpc_warnings GTest::gtest_main)
  gtest_discover_tests(vanderpol_fault_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
  # The full 700-step comparison, outside the default presets.
  add_test(NAME vanderpol_full_run
           COMMAND vanderpol --out ${CMAKE_CURRENT_BINARY_DIR}/full-run --no-plots)
  set_tests_properties(vanderpol_full_run PROPERTIES LABELS heavy TIMEOUT 3600)
  add_test(NAME vanderpol_long_horizon_full_run
           COMMAND vanderpol_test --gtest_also_run_disabled_tests
                   --gtest_filter=*DISABLED_LongHorizonFullLoop*)
  set_tests_properties(vanderpol_long_horizon_full_run PROPERTIES LABELS heavy TIMEOUT 3600)
endif()
