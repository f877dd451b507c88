# Runs one libFuzzer binary for ctest (see fuzz/CMakeLists.txt).
#   MODE=fuzz:   fuzz for TIME seconds, seed 1, on a fresh copy of SEEDS in WORK_DIR/corpus.
#   MODE=replay: run every file of REGRESSIONS once (the seeds if there is none), no fuzzing.
# Crash reproducers go to WORK_DIR/artifacts; nothing is written into the source tree.
cmake_minimum_required(VERSION 3.25)
foreach(var FUZZER SEEDS WORK_DIR MODE)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "run_fuzzer.cmake: ${var} is not set")
  endif()
endforeach()

file(REMOVE_RECURSE ${WORK_DIR})
file(MAKE_DIRECTORY ${WORK_DIR}/corpus ${WORK_DIR}/artifacts)
set(common -rss_limit_mb=2048 -timeout=10 -artifact_prefix=${WORK_DIR}/artifacts/)

if(MODE STREQUAL "fuzz")
  file(GLOB seeds ${SEEDS}/*)
  if(NOT seeds)
    message(FATAL_ERROR "no seed inputs in ${SEEDS}")
  endif()
  file(COPY ${seeds} DESTINATION ${WORK_DIR}/corpus)
  set(command ${FUZZER} ${common} -seed=1 -max_total_time=${TIME} -max_len=4096
      -print_final_stats=1 ${WORK_DIR}/corpus)
elseif(MODE STREQUAL "replay")
  file(GLOB inputs ${REGRESSIONS}/*)
  list(FILTER inputs EXCLUDE REGEX "/README[^/]*$")
  if(NOT inputs)
    message(STATUS "no regression inputs in ${REGRESSIONS}: replaying the seeds instead")
    file(GLOB inputs ${SEEDS}/*)
  endif()
  list(LENGTH inputs count)
  message(STATUS "replaying ${count} inputs")
  set(command ${FUZZER} ${common} ${inputs})
else()
  message(FATAL_ERROR "run_fuzzer.cmake: unknown MODE '${MODE}'")
endif()

execute_process(COMMAND ${command} WORKING_DIRECTORY ${WORK_DIR} RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  file(GLOB artifacts ${WORK_DIR}/artifacts/*)
  message(FATAL_ERROR "${FUZZER} failed (${rc}); reproducers: ${artifacts}")
endif()
