# What every example shares: the report library (the summary table, summary.json, the progress
# line, the plotting script's run) and gpmpc_add_example(), which builds an example the same
# way in the tree and on its own against an installed gpmpc (examples/pendulum/).
add_library(gpmpc_example_common STATIC report.cpp)
target_include_directories(gpmpc_example_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(gpmpc_example_common
  PUBLIC gpmpc::gpmpc PRIVATE nlohmann_json::nlohmann_json gpmpc_warnings)
target_compile_definitions(gpmpc_example_common PRIVATE GPMPC_PLOT_PYTHON="${GPMPC_PLOT_PYTHON}")

# gpmpc_add_example(<name> LIBRARY <sources…> [TESTS <test…>] [ENVIRONMENT <VAR=value…>])
# in the example's folder builds
#  - the library gpmpc_<name> from the LIBRARY sources (the setup shared by the program and its
#    tests), on gpmpc_example_common and gpmpc::ipopt;
#  - the program <name> from main.cpp, on the library and CLI11, with the path of the folder's
#    plot.py as GPMPC_<NAME>_PLOT_SCRIPT;
#  - with GPMPC_BUILD_TESTS, each GoogleTest program <test> from <test>.cpp (its tests
#    discovered, 900 s each), and the full run <name>_full_run (`<name> --no-plots`, label
#    `heavy`, outside the default test presets). ENVIRONMENT applies to all of them.
function(gpmpc_add_example name)
  cmake_parse_arguments(PARSE_ARGV 1 arg "" "" "LIBRARY;TESTS;ENVIRONMENT")
  set(library gpmpc_${name})
  add_library(${library} STATIC ${arg_LIBRARY})
  target_include_directories(${library} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
  target_link_libraries(${library} PUBLIC gpmpc_example_common gpmpc::ipopt
                        PRIVATE gpmpc_warnings)

  add_executable(${name} main.cpp)
  target_link_libraries(${name} PRIVATE ${library} CLI11::CLI11 gpmpc_warnings)
  string(TOUPPER ${name} upper)
  target_compile_definitions(${name} PRIVATE
    GPMPC_${upper}_PLOT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/plot.py")

  if(NOT GPMPC_BUILD_TESTS)
    return()
  endif()
  set(environment "")
  if(arg_ENVIRONMENT)
    set(environment ENVIRONMENT "${arg_ENVIRONMENT}")
  endif()
  foreach(test IN LISTS arg_TESTS)
    add_executable(${test} ${test}.cpp)
    target_link_libraries(${test} PRIVATE ${library} gpmpc_warnings GTest::gtest_main)
    gtest_discover_tests(${test} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900 ${environment})
  endforeach()
  add_test(NAME ${name}_full_run
           COMMAND ${name} --out ${CMAKE_CURRENT_BINARY_DIR}/full-run --no-plots)
  set_tests_properties(${name}_full_run PROPERTIES LABELS heavy TIMEOUT 3600 ${environment})
endfunction()
