# The Python package gpmpc: the native module gpmpc._gpmpc (pybind11) beside the package's
# Python files, laid out as an importable package in the build tree
# (PYTHONPATH=BUILD_DIR/python) and installed into GPMPC_PYTHON_INSTALL_DIR under the prefix
# (docs/python.md). One translation unit per component, compiled in parallel; none but the
# NMPC's instantiates the AD code.
set(GPMPC_PYTHON_PACKAGE_DIR ${PROJECT_BINARY_DIR}/python/gpmpc)

pybind11_add_module(gpmpc_python MODULE NO_EXTRAS
  src/module.cpp
  src/common.cpp
  src/models.cpp
  src/moments.cpp
  src/qp.cpp
  src/stage_qp.cpp
  src/dynamics.cpp
  src/mpc.cpp
  src/sim.cpp
)
target_link_libraries(gpmpc_python PRIVATE gpmpc gpmpc_warnings)
# The NMPC differentiates f in the AD scalars, which Python dynamics do not have: the module
# offers it with the example systems, whose f is compiled in C++. Their static libraries go
# into the module, so they are built position-independent.
if(TARGET gpmpc_vanderpol)
  target_sources(gpmpc_python PRIVATE src/nmpc.cpp src/examples.cpp)
  target_link_libraries(gpmpc_python PRIVATE gpmpc_vanderpol)
  # On the two that call into the NMPC's: the others stay as in a build without Ipopt.
  set_source_files_properties(src/module.cpp src/sim.cpp PROPERTIES
                              COMPILE_DEFINITIONS GPMPC_PYTHON_WITH_NMPC)
  set_target_properties(gpmpc_vanderpol gpmpc_example_common PROPERTIES
                        POSITION_INDEPENDENT_CODE ON)
endif()
# The module's numbers are those of the library: the same Eigen alignment and flags.
file(RELATIVE_PATH GPMPC_PYTHON_TO_LIBDIR
     ${CMAKE_INSTALL_PREFIX}/${GPMPC_PYTHON_INSTALL_DIR}/gpmpc
     ${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_LIBDIR})
set_target_properties(gpmpc_python PROPERTIES
  OUTPUT_NAME _gpmpc
  LIBRARY_OUTPUT_DIRECTORY ${GPMPC_PYTHON_PACKAGE_DIR}
  # The installed module finds the installed libgpmpc wherever the prefix is.
  INSTALL_RPATH "$ORIGIN/${GPMPC_PYTHON_TO_LIBDIR}")

# The package's Python files, copied at configure time (re-copied when they change). The
# scikit-learn conversion is the import script itself, so the two cannot drift apart.
set(GPMPC_PYTHON_FILES gpmpc/__init__.py gpmpc/_gpmpc.pyi gpmpc/py.typed)
set(GPMPC_PYTHON_BUILD_FILES "")
foreach(file IN LISTS GPMPC_PYTHON_FILES)
  configure_file(${file} ${PROJECT_BINARY_DIR}/python/${file} COPYONLY)
  list(APPEND GPMPC_PYTHON_BUILD_FILES ${PROJECT_BINARY_DIR}/python/${file})
endforeach()
configure_file(${PROJECT_SOURCE_DIR}/scripts/import_sklearn.py
               ${GPMPC_PYTHON_PACKAGE_DIR}/_import_sklearn.py COPYONLY)
list(APPEND GPMPC_PYTHON_BUILD_FILES ${GPMPC_PYTHON_PACKAGE_DIR}/_import_sklearn.py)

install(TARGETS gpmpc_python LIBRARY DESTINATION ${GPMPC_PYTHON_INSTALL_DIR}/gpmpc)
install(FILES ${GPMPC_PYTHON_BUILD_FILES} DESTINATION ${GPMPC_PYTHON_INSTALL_DIR}/gpmpc)
# gpmpc.examples: its modules raise ImportError when the module has no NMPC (no Ipopt).
set(GPMPC_PYTHON_EXAMPLE_FILES gpmpc/examples/__init__.py gpmpc/examples/vanderpol.py
  gpmpc/examples/vanderpol.pyi)
foreach(file IN LISTS GPMPC_PYTHON_EXAMPLE_FILES)
  configure_file(${file} ${PROJECT_BINARY_DIR}/python/${file} COPYONLY)
  install(FILES ${PROJECT_BINARY_DIR}/python/${file}
          DESTINATION ${GPMPC_PYTHON_INSTALL_DIR}/gpmpc/examples)
endforeach()

if(GPMPC_BUILD_TESTS)
  add_subdirectory(tests)
endif()
