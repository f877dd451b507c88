# The README's program: built and run by ctest, and compared with the README's copy, so that
# the README cannot show code that does not compile or does not work.
add_executable(overview overview.cpp)
target_link_libraries(overview PRIVATE gpmpc::gpmpc gpmpc_warnings)
if(GPMPC_BUILD_TESTS)
  add_test(NAME overview_runs COMMAND overview)
  add_test(NAME overview_is_the_readme_program
           COMMAND ${CMAKE_COMMAND} -DREADME=${PROJECT_SOURCE_DIR}/README.md
                   -DPROGRAM=${CMAKE_CURRENT_SOURCE_DIR}/overview.cpp
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/check_readme.cmake)
endif()
