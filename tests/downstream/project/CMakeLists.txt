# A user project: what a downstream CMake project writes to use gpmpc. run_downstream.cmake
# builds it against an installed gpmpc and runs every program through ctest.
cmake_minimum_required(VERSION 3.25)
project(gpmpc_downstream LANGUAGES CXX)

option(DOWNSTREAM_WITH_IPOPT "Ask for gpmpc's ipopt component too" OFF)

if(DOWNSTREAM_WITH_IPOPT)
  find_package(gpmpc CONFIG REQUIRED COMPONENTS ipopt)
else()
  find_package(gpmpc CONFIG REQUIRED)
endif()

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
