# pkg-config files for builds without CMake: gpmpc.pc (the library) and, with Ipopt,
# gpmpc-ipopt.pc (the NMPC reference). Installed into <libdir>/pkgconfig and relocatable: the
# prefix is found from the .pc file's own place, so `cmake --install --prefix P` works for any P.
if(IS_ABSOLUTE "${CMAKE_INSTALL_LIBDIR}" OR IS_ABSOLUTE "${CMAKE_INSTALL_INCLUDEDIR}")
  set(GPMPC_PC_PREFIX "${CMAKE_INSTALL_PREFIX}")
  set(GPMPC_PC_LIBDIR "${CMAKE_INSTALL_FULL_LIBDIR}")
  set(GPMPC_PC_INCLUDEDIR "${CMAKE_INSTALL_FULL_INCLUDEDIR}")
else()
  file(RELATIVE_PATH up "/p/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/p")
  string(REGEX REPLACE "/$" "" up "${up}")
  set(GPMPC_PC_PREFIX "\${pcfiledir}/${up}")
  set(GPMPC_PC_LIBDIR "\${prefix}/${CMAKE_INSTALL_LIBDIR}")
  set(GPMPC_PC_INCLUDEDIR "\${prefix}/${CMAKE_INSTALL_INCLUDEDIR}")
endif()

# The compile flags a user needs are those the gpmpc target exports (EIGEN_MAX_ALIGN_BYTES,
# -march=native with GPMPC_NATIVE): read from the target, so the two cannot disagree.
get_target_property(definitions gpmpc INTERFACE_COMPILE_DEFINITIONS)
get_target_property(options gpmpc INTERFACE_COMPILE_OPTIONS)
set(GPMPC_PC_CFLAGS "")
foreach(definition IN LISTS definitions)
  if(definition)
    string(APPEND GPMPC_PC_CFLAGS " -D${definition}")
  endif()
endforeach()
foreach(option IN LISTS options)
  if(option)
    string(APPEND GPMPC_PC_CFLAGS " ${option}")
  endif()
endforeach()
if(GPMPC_PC_CFLAGS MATCHES "\\$<")
  message(FATAL_ERROR "gpmpc.pc: the exported compile flags contain a generator expression")
endif()

# A static libgpmpc carries LAPACK and the thread library (and libgpmpc_ipopt carries Ipopt) to
# the final link.
set(GPMPC_PC_LIBS_PRIVATE "")
set(GPMPC_IPOPT_PC_REQUIRES_PRIVATE "")
if(NOT BUILD_SHARED_LIBS)
  list(JOIN LAPACK_LIBRARIES " " GPMPC_PC_LIBS_PRIVATE)
  string(APPEND GPMPC_PC_LIBS_PRIVATE " ${CMAKE_THREAD_LIBS_INIT}")
  set(GPMPC_IPOPT_PC_REQUIRES_PRIVATE "ipopt")
endif()

configure_file(${CMAKE_CURRENT_LIST_DIR}/gpmpc.pc.in ${PROJECT_BINARY_DIR}/gpmpc.pc @ONLY)
install(FILES ${PROJECT_BINARY_DIR}/gpmpc.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
if(GPMPC_WITH_IPOPT)
  configure_file(${CMAKE_CURRENT_LIST_DIR}/gpmpc-ipopt.pc.in ${PROJECT_BINARY_DIR}/gpmpc-ipopt.pc
                 @ONLY)
  install(FILES ${PROJECT_BINARY_DIR}/gpmpc-ipopt.pc
          DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
endif()
