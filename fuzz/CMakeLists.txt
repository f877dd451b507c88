# libFuzzer targets for the two file readers. Configure with the `fuzz`
# preset (clang-14): `cmake --workflow --preset fuzz` builds both fuzzers and runs each one for
# 60 s on a copy of its seed corpus, then replays the checked-in regression inputs.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "GPMPC_BUILD_FUZZERS needs clang (libFuzzer), but the C++ compiler is "
                      "${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER}: use the `fuzz` preset or "
                      "-DCMAKE_CXX_COMPILER=clang++-14")
endif()

set(GPMPC_FUZZ_SANITIZERS "address,undefined" CACHE STRING
    "Sanitizers of the fuzz build, besides libFuzzer's coverage instrumentation")
set(GPMPC_FUZZ_TIME 60 CACHE STRING "Seconds each fuzz test of ctest fuzzes (-max_total_time)")
set(fuzz_flags -fno-omit-frame-pointer -fno-sanitize-recover=all)

# Only the library sources the readers and the QP fuzzer's solvers need, instrumented.
add_library(gpmpc_fuzz_io STATIC ${PROJECT_SOURCE_DIR}/src/gp/model_file.cpp ${GPMPC_QP_SOURCES})
target_compile_features(gpmpc_fuzz_io PUBLIC cxx_std_17)
target_include_directories(gpmpc_fuzz_io PUBLIC
  ${PROJECT_SOURCE_DIR}/include ${PROJECT_BINARY_DIR}/include)
target_link_libraries(gpmpc_fuzz_io PUBLIC Eigen3::Eigen Boost::headers
  PRIVATE nlohmann_json::nlohmann_json gpmpc_warnings)
target_compile_definitions(gpmpc_fuzz_io PUBLIC EIGEN_MAX_ALIGN_BYTES=32)
target_compile_options(gpmpc_fuzz_io PRIVATE
  -fsanitize=fuzzer-no-link,${GPMPC_FUZZ_SANITIZERS} ${fuzz_flags})

set(run_fuzzer ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzzer.cmake)
function(gpmpc_add_fuzzer name)
  set(target ${name}_fuzzer)
  add_executable(${target} ${target}.cpp)
  target_link_libraries(${target} PRIVATE gpmpc_fuzz_io gpmpc_warnings)
  target_compile_options(${target} PRIVATE -fsanitize=fuzzer,${GPMPC_FUZZ_SANITIZERS} ${fuzz_flags})
  target_link_options(${target} PRIVATE -fsanitize=fuzzer,${GPMPC_FUZZ_SANITIZERS})
  # Bounded fuzzing on a fresh copy of the seed corpus in the build tree (the source tree is
  # never written): a crash, sanitizer report, leak, timeout or out-of-memory fails the test.
  add_test(NAME fuzz_${name}
    COMMAND ${CMAKE_COMMAND} -DMODE=fuzz -DFUZZER=$<TARGET_FILE:${target}>
      -DSEEDS=${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name}
      -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/work/${name} -DTIME=${GPMPC_FUZZ_TIME}
      -P ${run_fuzzer})
  # Replays the checked-in inputs that once crashed (or the seeds while there are none).
  add_test(NAME fuzz_${name}_regressions
    COMMAND ${CMAKE_COMMAND} -DMODE=replay -DFUZZER=$<TARGET_FILE:${target}>
      -DSEEDS=${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name}
      -DREGRESSIONS=${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name}
      -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/work/${name}-replay
      -P ${run_fuzzer})
  set_tests_properties(fuzz_${name} PROPERTIES LABELS fuzz TIMEOUT 300)
  set_tests_properties(fuzz_${name}_regressions PROPERTIES LABELS fuzz TIMEOUT 120)
endfunction()

gpmpc_add_fuzzer(model_file)
gpmpc_add_fuzzer(qp_file)

# Regenerates the valid seeds with the library's writers (not built by default):
#   cmake --build build/fuzz --target fuzz_make_seeds && build/fuzz/fuzz/make_seeds fuzz/corpus
add_executable(fuzz_make_seeds EXCLUDE_FROM_ALL make_seeds.cpp)
set_target_properties(fuzz_make_seeds PROPERTIES OUTPUT_NAME make_seeds)
target_link_libraries(fuzz_make_seeds PRIVATE gpmpc_fuzz_io gpmpc_warnings)
target_link_options(fuzz_make_seeds PRIVATE -fsanitize=${GPMPC_FUZZ_SANITIZERS})
