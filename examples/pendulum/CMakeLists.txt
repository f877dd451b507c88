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
  add_subdirectory(../common ${CMAKE_CURRENT_BINARY_DIR}/common)  # and gpmpc_add_example()
  set(standalone TRUE)
  set(GPMPC_BUILD_TESTS OFF)  # the tree's tests need its CLI: a short run instead
endif()

gpmpc_add_example(pendulum LIBRARY pendulum.cpp TESTS pendulum_test)

if(standalone)
  enable_testing()
  add_test(NAME pendulum_short_run COMMAND pendulum --steps 20 --no-plots
           --out ${CMAKE_CURRENT_BINARY_DIR}/short-run)
elseif(GPMPC_BUILD_TESTS)
  # pendulum_test also runs `gpmpc fit` on the example's training data.
  target_link_libraries(pendulum_test PRIVATE nlohmann_json::nlohmann_json)
  target_compile_definitions(pendulum_test PRIVATE GPMPC_CLI_PATH="$<TARGET_FILE:gpmpc_cli>")
  add_dependencies(pendulum_test gpmpc_cli)
  # NL-EM at Np = 200 on the whole loop, outside the default presets.
  add_test(NAME pendulum_long_horizon_full_run
           COMMAND pendulum_test --gtest_also_run_disabled_tests
                   --gtest_filter=*DISABLED_LongHorizonFullLoop*)
  set_tests_properties(pendulum_long_horizon_full_run PROPERTIES LABELS heavy TIMEOUT 3600)
endif()
