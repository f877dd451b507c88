# The Van der Pol example: a library with the setup (shared by the program and its test), the
# program, the plotting script, and the tests: vanderpol_test, vanderpol_fault_test (fault
# injection in shortened closed loops, docs/reliability.md) and the full 700-step comparison.
gpmpc_add_example(vanderpol LIBRARY vanderpol.cpp TESTS vanderpol_test vanderpol_fault_test)

if(GPMPC_BUILD_TESTS)
  # NL-EM at Np = 200 on the whole loop, outside the default presets.
  add_test(NAME vanderpol_long_horizon_full_run
           COMMAND vanderpol_test --gtest_also_run_disabled_tests
                   --gtest_filter=*DISABLED_LongHorizonFullLoop*)
  set_tests_properties(vanderpol_long_horizon_full_run PROPERTIES LABELS heavy TIMEOUT 3600)
endif()
