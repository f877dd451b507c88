# The pendulum example (docs/tutorial.md). Built in the tree with the other examples, or on its
# own against an installed gpmpc, as a user's project would be:
#   cmake -S examples/pendulum -B build-pendulum -DCMAKE_PREFIX_PATH=<prefix>
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  cmake_minimum_required(VERSION 3.25)
  project(gpmpc_pendulum LANGUAGES CXX)
  find_package(gpmpc 0.1 CONFIG REQUIRED COMPONENTS ipopt)
  find_package(CLI11 REQUIRED)
  find_package(nlohmann_json 3.10 REQUIRED)
  find_program(GPMPC_PLOT_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
  add_library(gpmpc_warnings INTERFACE)
  add_subdirectory(../common ${CMAKE_CURRENT_BINARY_DIR}/common)
  set(standalone TRUE)
endif()

add_library(gpmpc_pendulum STATIC pendulum.cpp)
target_include_directories(gpmpc_pendulum PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(gpmpc_pendulum PUBLIC gpmpc_example_common gpmpc::ipopt
                      PRIVATE gpmpc_warnings)

add_executable(pendulum main.cpp)
target_link_libraries(pendulum PRIVATE gpmpc_pendulum CLI11::CLI11 gpmpc_warnings)
target_compile_definitions(pendulum PRIVATE
  GPMPC_PENDULUM_PLOT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/plot.py")

if(standalone)
  enable_testing()
  add_test(NAME pendulum_short_run COMMAND pendulum --steps 20 --no-plots
           --out ${CMAKE_CURRENT_BINARY_DIR}/short-run)
elseif(GPMPC_BUILD_TESTS)
  add_executable(pendulum_test pendulum_test.cpp)
  target_link_libraries(pendulum_test PRIVATE gpmpc_pendulum nlohmann_json::nlohmann_json
                        gpmpc_warnings GTest::gtest_main)
  target_compile_definitions(pendulum_test PRIVATE GPMPC_CLI_PATH="$<TARGET_FILE:gpmpc_cli>")
  add_dependencies(pendulum_test gpmpc_cli)
  gtest_discover_tests(pendulum_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
  add_test(NAME pendulum_full_run
           COMMAND pendulum --out ${CMAKE_CURRENT_BINARY_DIR}/full-run --no-plots)
  set_tests_properties(pendulum_full_run PROPERTIES LABELS heavy TIMEOUT 3600)
  add_test(NAME pendulum_long_horizon_full_run
           COMMAND pendulum_test --gtest_also_run_disabled_tests
                   --gtest_filter=*DISABLED_LongHorizonFullLoop*)
  set_tests_properties(pendulum_long_horizon_full_run PROPERTIES LABELS heavy TIMEOUT 3600)
endif()
