# The package's tests: one pytest file per component, each a ctest test, run on the package
# in the build tree. They compare with independent references: the gpmpc CLI (predictions,
# moments), scikit-learn, finite differences, a second solution of the same QP, and the C++
# Van der Pol program. Needs pytest for the module's interpreter (Debian: python3-pytest).
execute_process(COMMAND ${Python_EXECUTABLE} -c "import pytest, numpy"
                RESULT_VARIABLE GPMPC_PYTEST_MISSING OUTPUT_QUIET ERROR_QUIET)
if(GPMPC_PYTEST_MISSING)
  message(STATUS "gpmpc: pytest or numpy missing for ${Python_EXECUTABLE}: Python tests skipped")
  return()
endif()

set(GPMPC_PYTHON_TEST_ENV
  PYTHONPATH=${PROJECT_BINARY_DIR}/python
  GPMPC_CLI=$<TARGET_FILE:gpmpc_cli>
  PYTHONDONTWRITEBYTECODE=1
  OPENBLAS_NUM_THREADS=1)
if(TARGET vanderpol)
  list(APPEND GPMPC_PYTHON_TEST_ENV GPMPC_VANDERPOL=$<TARGET_FILE:vanderpol>)
endif()

function(gpmpc_add_python_test name)
  add_test(NAME python_${name}
    COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider
            ${CMAKE_CURRENT_SOURCE_DIR}/test_${name}.py
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(python_${name} PROPERTIES ENVIRONMENT "${GPMPC_PYTHON_TEST_ENV}"
    TIMEOUT 300 ${ARGN})
endfunction()

gpmpc_add_python_test(models)
gpmpc_add_python_test(sparse_models)
gpmpc_add_python_test(moments)
gpmpc_add_python_test(dynamics)
gpmpc_add_python_test(lpv)
gpmpc_add_python_test(qp)
gpmpc_add_python_test(stage_qp)
gpmpc_add_python_test(sim)
# Its comparison with the C++ program is skipped where that is not built (no examples or no
# Ipopt); the example's own closed loop runs everywhere.
gpmpc_add_python_test(vanderpol)
# The Ipopt NMPC on the Van der Pol system against the C++ program's rows (skipped without
# Ipopt, the comparison also where the program is not built).
gpmpc_add_python_test(nmpc)
