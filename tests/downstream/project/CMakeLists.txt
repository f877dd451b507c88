# A user project: what a downstream CMake project writes to use gpmpc. run_downstream.cmake
# builds it against an installed gpmpc and runs every program through ctest.
cmake_minimum_required(VERSION 3.25)
project(gpmpc_downstream LANGUAGES CXX)

option(DOWNSTREAM_WITH_IPOPT "Ask for gpmpc's ipopt component too" OFF)
option(DOWNSTREAM_WITH_CHOLMOD "Ask for gpmpc's cholmod component too" OFF)

set(components "")
if(DOWNSTREAM_WITH_IPOPT)
  list(APPEND components ipopt)
endif()
if(DOWNSTREAM_WITH_CHOLMOD)
  list(APPEND components cholmod)
endif()
find_package(gpmpc CONFIG REQUIRED COMPONENTS ${components})

enable_testing()
# downstream_program(NAME SOURCE TARGETS...): a program of one source file linking TARGETS,
# run as a test (it exits 0 when its checks pass).
function(downstream_program name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE ${ARGN})
  add_test(NAME ${name} COMMAND ${name})
endfunction()

# gpmpc::ipopt is used from outside by the pendulum example, which run_downstream.cmake builds
# as a project of its own against the same prefix (its NL-EM row is the NMPC reference).
downstream_program(downstream main.cpp gpmpc::gpmpc)
# The sparse QP solver, without SuiteSparse headers or libraries named by the user.
if(DOWNSTREAM_WITH_CHOLMOD)
  downstream_program(downstream_cholmod cholmod_main.cpp gpmpc::cholmod)
endif()
