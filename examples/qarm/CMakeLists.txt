# The QArm example (the paper's §5.1): a library with the arm model, the data and GPs, the
# problem and controllers, and the program's report (shared by the program and its tests), the
# program, the plotting script, and the tests: qarm_test, qarm_fault_test (fault injection in a
# shortened closed loop, docs/reliability.md) and the full 175-step comparison of all five
# controllers at the paper's settings (about 3 minutes on 2 cores, most of it NL-Taylor).
find_package(orocos_kdl REQUIRED)  # Debian: liborocos-kdl-dev (rigid-body dynamics)

gpmpc_add_example(qarm
  LIBRARY qarm_model.cpp qarm_data.cpp qarm_controllers.cpp qarm_report.cpp
  TESTS qarm_test qarm_fault_test
  ENVIRONMENT OPENBLAS_NUM_THREADS=1)
target_include_directories(gpmpc_qarm SYSTEM PRIVATE ${orocos_kdl_INCLUDE_DIRS})
target_link_libraries(gpmpc_qarm PRIVATE ${orocos_kdl_LIBRARIES})
