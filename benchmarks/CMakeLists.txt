find_package(benchmark REQUIRED)

add_executable(moments_benchmark moments_benchmark.cpp moments_floor_kernels.cpp)
target_link_libraries(moments_benchmark PRIVATE gpmpc::gpmpc gpmpc_warnings benchmark::benchmark_main)
target_include_directories(moments_benchmark PRIVATE ${PROJECT_SOURCE_DIR}/tests)

# The floor of BM_ExactMomentsFloor at wider ISAs than the build's: the same kernels compiled
# with -mavx2 -mfma and with -mavx512f -mavx512dq, called only when __builtin_cpu_supports says
# the CPU runs them. Eigen picks its packet width from the compiler's flags, not from target
# attributes, hence whole translation units with their own flags; and each is a shared library
# exporting its entry point alone (moments_floor.map), because in one link the same Eigen
# template instantiations compiled for different ISAs would be merged, and the evaluator could
# end up running (or crashing on) the AVX-512 copy.
find_library(GPMPC_LIBMVEC mvec)
set(floor_isas)
if(CMAKE_SYSTEM_NAME STREQUAL "Linux" AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64"
   AND CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set(floor_isas AVX2 AVX512)
endif()
set(floor_flags_AVX2 -mavx2 -mfma)
# GCC 12's avx512fintrin.h trips its own -Wmaybe-uninitialized (_mm256_undefined_pd, inlined
# into Eigen's reductions); nothing of ours is uninitialised.
set(floor_flags_AVX512 -mavx512f -mavx512dq -mavx2 -mfma
    $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
foreach(isa IN LISTS floor_isas)
  string(TOLOWER ${isa} name)
  add_library(moments_floor_${name} SHARED moments_floor_kernels.cpp)
  target_compile_options(moments_floor_${name} PRIVATE ${floor_flags_${isa}})
  # The alignment libgpmpc exports, as the evaluator would be compiled at this ISA.
  target_compile_definitions(moments_floor_${name} PRIVATE GPMPC_FLOOR_ISA_${isa}
                             EIGEN_MAX_ALIGN_BYTES=32)
  target_include_directories(moments_floor_${name} PRIVATE ${PROJECT_SOURCE_DIR}/include)
  target_link_libraries(moments_floor_${name} PRIVATE Eigen3::Eigen gpmpc_warnings)
  set_target_properties(moments_floor_${name} PROPERTIES CXX_VISIBILITY_PRESET hidden
                        VISIBILITY_INLINES_HIDDEN ON
                        LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/moments_floor.map)
  target_link_options(moments_floor_${name} PRIVATE
                      -Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/moments_floor.map)
  target_link_libraries(moments_benchmark PRIVATE moments_floor_${name})
  target_compile_definitions(moments_benchmark PRIVATE GPMPC_FLOOR_HAS_${isa})
endforeach()
# glibc's vector exp, compared with the Cody–Waite kernel at each ISA.
if(GPMPC_LIBMVEC AND floor_isas)
  set(floor_targets moments_benchmark)
  foreach(isa IN LISTS floor_isas)
    string(TOLOWER moments_floor_${isa} target)
    list(APPEND floor_targets ${target})
  endforeach()
  foreach(target IN LISTS floor_targets)
    target_compile_definitions(${target} PRIVATE GPMPC_FLOOR_HAS_LIBMVEC)
    target_link_libraries(${target} PRIVATE ${GPMPC_LIBMVEC})
  endforeach()
endif()
# SLEEF's vector exp (Debian libsleef-dev), the same comparison; optional.
find_library(GPMPC_SLEEF sleef)
find_path(GPMPC_SLEEF_INCLUDE sleef.h)
if(GPMPC_SLEEF AND GPMPC_SLEEF_INCLUDE AND floor_isas)
  foreach(target moments_benchmark moments_floor_avx2 moments_floor_avx512)
    target_compile_definitions(${target} PRIVATE GPMPC_FLOOR_HAS_SLEEF)
    target_include_directories(${target} PRIVATE ${GPMPC_SLEEF_INCLUDE})
    target_link_libraries(${target} PRIVATE ${GPMPC_SLEEF})
  endforeach()
endif()

add_executable(training_benchmark training_benchmark.cpp)
target_link_libraries(training_benchmark PRIVATE gpmpc::gpmpc gpmpc_warnings benchmark::benchmark_main)
target_include_directories(training_benchmark PRIVATE ${PROJECT_SOURCE_DIR}/tests)

add_executable(qp_benchmark qp_benchmark.cpp)
target_link_libraries(qp_benchmark PRIVATE gpmpc::gpmpc gpmpc_warnings benchmark::benchmark_main)
target_include_directories(qp_benchmark PRIVATE ${PROJECT_SOURCE_DIR}/tests)

add_executable(lpv_benchmark lpv_benchmark.cpp)
target_link_libraries(lpv_benchmark PRIVATE gpmpc::gpmpc gpmpc_warnings benchmark::benchmark_main)
target_include_directories(lpv_benchmark PRIVATE ${PROJECT_SOURCE_DIR}/tests)
if(GPMPC_WITH_CHOLMOD)
  target_link_libraries(lpv_benchmark PRIVATE gpmpc::cholmod)
  target_compile_definitions(lpv_benchmark PRIVATE GPMPC_WITH_CHOLMOD)
endif()

add_executable(qp_sparse_benchmark qp_sparse_benchmark.cpp)
target_link_libraries(qp_sparse_benchmark PRIVATE gpmpc::gpmpc gpmpc_warnings benchmark::benchmark_main)
target_include_directories(qp_sparse_benchmark PRIVATE ${PROJECT_SOURCE_DIR}/tests)
if(GPMPC_WITH_CHOLMOD)
  target_link_libraries(qp_sparse_benchmark PRIVATE gpmpc::cholmod)
  target_compile_definitions(qp_sparse_benchmark PRIVATE GPMPC_WITH_CHOLMOD)
endif()

add_executable(online_benchmark online_benchmark.cpp)
target_link_libraries(online_benchmark PRIVATE gpmpc::gpmpc gpmpc_warnings benchmark::benchmark_main)
target_include_directories(online_benchmark PRIVATE ${PROJECT_SOURCE_DIR}/tests)

# The dictionary's stop rules on a family of logs: prints the table of docs/fitting.md.
add_executable(dictionary_rules dictionary_rules.cpp)
target_link_libraries(dictionary_rules PRIVATE gpmpc::gpmpc gpmpc_warnings)
target_include_directories(dictionary_rules PRIVATE ${PROJECT_SOURCE_DIR}/tests)

# Sparse (inducing-point) GP training on 20 000 rows: fit time and held-out RMSE of VFE and
# FITC beside the dictionary GP of the same size.
add_executable(sparse_fit sparse_fit.cpp)
target_link_libraries(sparse_fit PRIVATE gpmpc::gpmpc gpmpc_warnings)
