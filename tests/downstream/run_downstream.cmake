# Installs gpmpc into a fresh prefix, then, against that prefix only:
#  1. configures, builds and runs (ctest) the user project project/ with find_package(gpmpc
#     CONFIG REQUIRED), asking for COMPONENTS ipopt (cholmod) when gpmpc was built with Ipopt
#     (CHOLMOD);
#     With Ipopt, also the pendulum example (examples/pendulum/) as an outside project, built
#     and run as a user who copied it would;
#  2. checks that find_package accepts the same MAJOR.MINOR and refuses, with a message, what
#     the installed gpmpc cannot give: a component that does not exist, ipopt or cholmod when it
#     was not built, an incompatible version;
#  3. compiles and runs pkgconfig/main.cpp with nothing but `pkg-config --cflags --libs gpmpc`;
#  4. runs the installed command-line tool;
#  5. with the Python package (-DPYTHON=interpreter -DPYTHON_DIR=its directory under the
#     prefix), imports it from the prefix and checks that it runs on the installed libgpmpc.
# Run by ctest (test downstream_find_package).
foreach(var SOURCE_DIR BINARY_DIR WORK_DIR LIBDIR CXX_COMPILER WITH_IPOPT WITH_CHOLMOD VERSION)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "run_downstream.cmake needs -D${var}=...")
  endif()
endforeach()

file(REMOVE_RECURSE ${WORK_DIR})
set(prefix ${WORK_DIR}/prefix)
set(here ${SOURCE_DIR}/tests/downstream)

function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  message("${out}")
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "command failed (${rc}): ${ARGN}\n${out}\n${err}")
  endif()
endfunction()

# Configures request/ with find_package(gpmpc <request...>); it must fail, saying `expected`.
function(expect_refusal expected)
  string(MAKE_C_IDENTIFIER "${ARGN}" name)
  list(JOIN ARGN " " request)
  execute_process(COMMAND ${CMAKE_COMMAND} -S ${here}/request -B ${WORK_DIR}/request-${name}
                          -DCMAKE_PREFIX_PATH=${prefix} "-DGPMPC_REQUEST=${ARGN}"
                  RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(rc EQUAL 0)
    message(FATAL_ERROR "find_package(gpmpc ${request}) succeeded; it must fail\n${out}")
  endif()
  string(REGEX REPLACE "[ \t\r\n]+" " " said "${err}")  # CMake wraps its messages
  string(FIND "${said}" "${expected}" at)
  if(at LESS 0)
    message(FATAL_ERROR "find_package(gpmpc ${request}) failed without saying '${expected}':\n${err}")
  endif()
  message("find_package(gpmpc ${request}) refused as it must: ${expected}")
endfunction()

run(${CMAKE_COMMAND} --install ${BINARY_DIR} --prefix ${prefix})

# 1. The user project.
run(${CMAKE_COMMAND} -S ${here}/project -B ${WORK_DIR}/build
    -DCMAKE_PREFIX_PATH=${prefix} -DCMAKE_BUILD_TYPE=${BUILD_TYPE}
    -DCMAKE_CXX_COMPILER=${CXX_COMPILER} "-DCMAKE_CXX_COMPILER_LAUNCHER=${CXX_LAUNCHER}"
    -DDOWNSTREAM_WITH_IPOPT=${WITH_IPOPT} -DDOWNSTREAM_WITH_CHOLMOD=${WITH_CHOLMOD}
    "-DCMAKE_CXX_FLAGS=${CXX_FLAGS}" "-DCMAKE_EXE_LINKER_FLAGS=${LINKER_FLAGS}")
run(${CMAKE_COMMAND} --build ${WORK_DIR}/build --parallel 2)
run(${CMAKE_COMMAND} -E chdir ${WORK_DIR}/build ${CMAKE_CTEST_COMMAND} --output-on-failure)

if(WITH_IPOPT)
  run(${CMAKE_COMMAND} -S ${SOURCE_DIR}/examples/pendulum -B ${WORK_DIR}/pendulum
      -DCMAKE_PREFIX_PATH=${prefix} -DCMAKE_BUILD_TYPE=${BUILD_TYPE}
      -DCMAKE_CXX_COMPILER=${CXX_COMPILER} "-DCMAKE_CXX_COMPILER_LAUNCHER=${CXX_LAUNCHER}"
      "-DCMAKE_CXX_FLAGS=${CXX_FLAGS}" "-DCMAKE_EXE_LINKER_FLAGS=${LINKER_FLAGS}")
  run(${CMAKE_COMMAND} --build ${WORK_DIR}/pendulum --parallel 2)
  run(${CMAKE_COMMAND} -E chdir ${WORK_DIR}/pendulum ${CMAKE_CTEST_COMMAND} --output-on-failure)
endif()

# 2. Requests that must fail.
expect_refusal("gpmpc has no component 'nmpc'" CONFIG REQUIRED COMPONENTS nmpc)
if(NOT WITH_IPOPT)
  expect_refusal("Component 'ipopt' was not built" CONFIG REQUIRED COMPONENTS ipopt)
endif()
if(NOT WITH_CHOLMOD)
  expect_refusal("Component 'cholmod' was not built" CONFIG REQUIRED COMPONENTS cholmod)
endif()
# Until 1.0 only the same MAJOR.MINOR is compatible (SameMinorVersion): 0.1.x refuses 0.0 as
# well as 0.2, which SameMajorVersion would accept.
string(REPLACE "." ";" parts "${VERSION}")
list(GET parts 0 major)
list(GET parts 1 minor)
math(EXPR next_minor "${minor} + 1")
run(${CMAKE_COMMAND} -S ${here}/request -B ${WORK_DIR}/request-same-minor
    -DCMAKE_PREFIX_PATH=${prefix} "-DGPMPC_REQUEST=${major}.${minor};CONFIG;REQUIRED")
expect_refusal("compatible with requested version" ${major}.${next_minor} CONFIG REQUIRED)
if(major EQUAL 0 AND minor GREATER 0)
  math(EXPR previous_minor "${minor} - 1")
  expect_refusal("compatible with requested version" 0.${previous_minor} CONFIG REQUIRED)
endif()

# 3. A build with pkg-config only.
find_program(PKG_CONFIG_EXECUTABLE pkg-config REQUIRED)
set(lib_dir ${prefix}/${LIBDIR})
set(pc_dir ${lib_dir}/pkgconfig)
set(ENV{PKG_CONFIG_PATH} ${pc_dir})
execute_process(COMMAND ${PKG_CONFIG_EXECUTABLE} --cflags --libs gpmpc
                RESULT_VARIABLE rc OUTPUT_VARIABLE pc_flags ERROR_VARIABLE err
                OUTPUT_STRIP_TRAILING_WHITESPACE)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "pkg-config --cflags --libs gpmpc failed:\n${err}")
endif()
message("pkg-config --cflags --libs gpmpc: ${pc_flags}")
separate_arguments(pc_flags UNIX_COMMAND "${pc_flags}")
separate_arguments(cxx_flags UNIX_COMMAND "${CXX_FLAGS} ${LINKER_FLAGS}")
file(MAKE_DIRECTORY ${WORK_DIR}/pkgconfig)
run(${CXX_LAUNCHER} ${CXX_COMPILER} -std=c++17 -O1 ${cxx_flags} ${here}/pkgconfig/main.cpp ${pc_flags}
    -Wl,-rpath,${lib_dir} -o ${WORK_DIR}/pkgconfig/downstream_pkgconfig)
run(${WORK_DIR}/pkgconfig/downstream_pkgconfig)
if(WITH_IPOPT)
  run(${PKG_CONFIG_EXECUTABLE} --exists --print-errors gpmpc-ipopt)
endif()

# 4. The installed command-line tool runs from the prefix too.
run(${prefix}/bin/gpmpc --version)

# 5. The installed Python package imports from the prefix alone and loads the prefix's library.
if(PYTHON)
  set(check [=[
import sys, gpmpc
prefix = sys.argv[1]
if hasattr(gpmpc, "NmpcController"):  # with Ipopt: the example system the NMPC runs on
    from gpmpc.examples import vanderpol
    assert vanderpol.Settings().horizon == 50 and gpmpc.NmpcSettings().max_iterations == 200
assert gpmpc._gpmpc.__file__.startswith(prefix), gpmpc._gpmpc.__file__
libraries = {line.split()[-1] for line in open("/proc/self/maps") if "libgpmpc" in line}
assert libraries and all(path.startswith(prefix) for path in libraries), libraries
model = gpmpc.GpModel.from_json('{"format": "gpmpc.gp/1", "input_dim": 1, "outputs": [{"kernel": '
    '"se_ard", "signal_std": 1, "lengthscales": [1], "noise_std": 0.1, "inputs": [[0]], "targets": [1]}]}')
mean, variance = model.predict([[0.0]])
assert abs(mean[0, 0] - 1 / 1.01) < 1e-12, mean
print("installed gpmpc", gpmpc.__version__, "imports from", gpmpc.__file__)
]=])
  run(${CMAKE_COMMAND} -E env PYTHONPATH=${prefix}/${PYTHON_DIR} PYTHONDONTWRITEBYTECODE=1
      ${PYTHON} -c "${check}" ${prefix})
endif()
