find_package(benchmark REQUIRED)

add_executable(moments_benchmark moments_benchmark.cpp)
target_link_libraries(moments_benchmark PRIVATE gpmpc::gpmpc gpmpc_warnings benchmark::benchmark_main)
target_include_directories(moments_benchmark PRIVATE ${PROJECT_SOURCE_DIR}/tests)

add_executable(training_benchmark training_benchmark.cpp)
target_link_libraries(training_benchmark PRIVATE gpmpc::gpmpc gpmpc_warnings benchmark::benchmark_main)
target_include_directories(training_benchmark PRIVATE ${PROJECT_SOURCE_DIR}/tests)

add_executable(qp_benchmark qp_benchmark.cpp)
target_link_libraries(qp_benchmark PRIVATE gpmpc::gpmpc gpmpc_warnings benchmark::benchmark_main)
target_include_directories(qp_benchmark PRIVATE ${PROJECT_SOURCE_DIR}/tests)

add_executable(lpv_benchmark lpv_benchmark.cpp)
target_link_libraries(lpv_benchmark PRIVATE gpmpc::gpmpc gpmpc_warnings benchmark::benchmark_main)
target_include_directories(lpv_benchmark PRIVATE ${PROJECT_SOURCE_DIR}/tests)

add_executable(qp_sparse_benchmark qp_sparse_benchmark.cpp)
target_link_libraries(qp_sparse_benchmark PRIVATE gpmpc::gpmpc gpmpc_warnings benchmark::benchmark_main)
target_include_directories(qp_sparse_benchmark PRIVATE ${PROJECT_SOURCE_DIR}/tests)

add_executable(online_benchmark online_benchmark.cpp)
target_link_libraries(online_benchmark PRIVATE gpmpc::gpmpc gpmpc_warnings benchmark::benchmark_main)
target_include_directories(online_benchmark PRIVATE ${PROJECT_SOURCE_DIR}/tests)
