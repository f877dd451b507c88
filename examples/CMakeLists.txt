# The examples: each is a program a user runs (the README's first command runs Van der Pol),
# a library with its setup so that a shortened closed loop runs in ctest, and a full run
# labelled `heavy` (outside the default test presets): gpmpc_add_example() in common/ builds
# these for Van der Pol, its online-learning variant, QArm and the pendulum.
if(GPMPC_BUILD_TESTS)
  find_package(GTest REQUIRED)  # imported targets are directory-scoped: tests/ has its own
  include(GoogleTest)
endif()
# The plotting scripts use Debian's python3-matplotlib, which belongs to the system python3
# (/usr/bin), not to whatever python3 comes first on PATH (pyenv, conda).
find_program(GPMPC_PLOT_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT GPMPC_PLOT_PYTHON)
  find_program(GPMPC_PLOT_PYTHON NAMES python3)
endif()
add_subdirectory(common)
add_subdirectory(overview)
# Van der Pol, QArm and the pendulum compare LPV-MPC with the Ipopt NMPC rows (NL-EM,
# NL-Taylor): without Ipopt (GPMPC_WITH_IPOPT=OFF) they are not built.
if(NOT GPMPC_WITH_IPOPT)
  message(STATUS "gpmpc: examples vanderpol, qarm and pendulum need Ipopt (GPMPC_WITH_IPOPT=OFF): skipped")
  return()
endif()
add_subdirectory(vanderpol)
add_subdirectory(online)  # learning in the loop, on the Van der Pol library
add_subdirectory(qarm)
add_subdirectory(pendulum)
