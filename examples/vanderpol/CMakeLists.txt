# The Van der Pol example: a library with the setup (shared by the program and its test), the
# program, the plotting script, and the tests: vanderpol_test, vanderpol_fault_test (fault
# injection in shortened closed loops, docs/reliability.md) and the full 700-step comparison.
gpmpc_add_example(vanderpol LIBRARY vanderpol.cpp TESTS vanderpol_test vanderpol_fault_test)
