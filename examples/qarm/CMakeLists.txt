# The QArm example (the paper's §5.1): a library with the arm model, data, GPs, problem and
# controllers (shared by the program and its test), the program, the plotting script, the tests.
find_package(orocos_kdl REQUIRED)  # Debian: liborocos-kdl-dev (rigid-body dynamics)

add_library(gpmpc_qarm STATIC qarm_model.cpp qarm_data.cpp qarm_controllers.cpp)
target_include_directories(gpmpc_qarm PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_include_directories(gpmpc_qarm SYSTEM PRIVATE ${orocos_kdl_INCLUDE_DIRS})
target_link_libraries(gpmpc_qarm PUBLIC gpmpc_example_common gpmpc::ipopt
                      PRIVATE ${orocos_kdl_LIBRARIES} gpmpc_warnings)

add_executable(qarm main.cpp)
target_link_libraries(qarm PRIVATE gpmpc_qarm CLI11::CLI11 gpmpc_warnings)
target_compile_definitions(qarm PRIVATE GPMPC_QARM_PLOT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/plot.py")

if(GPMPC_BUILD_TESTS)
  add_executable(qarm_test qarm_test.cpp)
  target_link_libraries(qarm_test PRIVATE gpmpc_qarm gpmpc_warnings GTest::gtest_main)
  gtest_discover_tests(qarm_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
  # Fault injection in a shortened closed loop (docs/reliability.md).
  add_executable(qarm_fault_test qarm_fault_test.cpp)
  target_link_libraries(qarm_fault_test PRIVATE gpmpc_qarm gpmpc_warnings GTest::gtest_main)
  gtest_discover_tests(qarm_fault_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600
                       ENVIRONMENT OPENBLAS_NUM_THREADS=1)
  # The full 175-step comparison of all five controllers at the paper's settings, outside the
  # default presets (about 3 minutes on 2 cores, most of it NL-Taylor).
  add_test(NAME qarm_full_run
           COMMAND qarm --out ${CMAKE_CURRENT_BINARY_DIR}/full-run --no-plots)
  set_tests_properties(qarm_full_run PROPERTIES LABELS heavy TIMEOUT 3600
                       ENVIRONMENT OPENBLAS_NUM_THREADS=1)
endif()
