# The online-learning example: the Van der Pol plant and LPV-EM of examples/vanderpol/, once with
# the offline-trained friction GP and once with a GP that starts from three samples and learns
# from the closed loop's own measurements (docs/online.md, "The example").
# The test is online_example_test: tests/ has the library's online_test.
gpmpc_add_example(online LIBRARY online.cpp TESTS online_example_test)
target_link_libraries(gpmpc_online PUBLIC gpmpc_vanderpol)
