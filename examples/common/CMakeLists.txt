# What every example prints and writes: the summary table, summary.json, the progress line.
add_library(gpmpc_example_common STATIC report.cpp)
target_include_directories(gpmpc_example_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(gpmpc_example_common
  PUBLIC gpmpc::gpmpc PRIVATE nlohmann_json::nlohmann_json gpmpc_warnings)
target_compile_definitions(gpmpc_example_common PRIVATE GPMPC_PLOT_PYTHON="${GPMPC_PLOT_PYTHON}")
