# find_package(gpmpc ${GPMPC_REQUEST}) with the arguments run_downstream.cmake passes: requests
# an installed gpmpc must refuse (a component it lacks, an incompatible version) with a message.
cmake_minimum_required(VERSION 3.25)
project(gpmpc_request LANGUAGES NONE)
find_package(gpmpc ${GPMPC_REQUEST})
