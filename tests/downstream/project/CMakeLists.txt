# A minimal user project: what a downstream CMake project writes to use gpmpc.
cmake_minimum_required(VERSION 3.25)
project(gpmpc_downstream LANGUAGES CXX)

find_package(gpmpc CONFIG REQUIRED)

add_executable(downstream main.cpp)
target_link_libraries(downstream PRIVATE gpmpc::gpmpc)
