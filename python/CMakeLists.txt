# The Python package: the extension module atnet._atnet (pybind11) and the pure-Python parts
# (atnet/__init__.py, atnet/batch.py), assembled into ${PROJECT_BINARY_DIR}/python/atnet so that
# PYTHONPATH=build/python imports it, and installed by cmake --install.
find_package(Python3 COMPONENTS Interpreter Development.Module)
if(Python3_FOUND)
  find_package(pybind11 CONFIG QUIET)
endif()
if(NOT Python3_FOUND OR NOT pybind11_FOUND)
  message(STATUS "pybind11 or the Python development files not found: the Python package is skipped")
  set(ATNET_PYTHON_BUILT OFF PARENT_SCOPE)
  return()
endif()
set(ATNET_PYTHON_BUILT ON PARENT_SCOPE)

# The libraries go into the extension module, a shared object: position-independent code.
set_target_properties(at graph graph_io graph_tasks PROPERTIES POSITION_INDEPENDENT_CODE ON)
if(ATNET_HAVE_CERES)
  set_target_properties(graph_ceres PROPERTIES POSITION_INDEPENDENT_CODE ON)
endif()
set(ATNET_PYTHON_DIR ${PROJECT_BINARY_DIR}/python/atnet)
# No link-time optimisation of the bindings (pybind11 adds it unless this is defined): the work is in
# the libraries, and its serial LTRANS step printed a linker warning in every build.
set(CMAKE_INTERPROCEDURAL_OPTIMIZATION OFF)
pybind11_add_module(_atnet MODULE
  src/module.cpp
  src/convert.cpp
  src/bind_algebra.cpp
  src/bind_network.cpp
  src/bind_recursive.cpp
  src/bind_study.cpp
)
target_link_libraries(_atnet PRIVATE atnet::atnet)  # the library only: nothing of apps/
target_compile_options(_atnet PRIVATE ${ATNET_WARNINGS})
set_target_properties(_atnet PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${ATNET_PYTHON_DIR})
foreach(f __init__.py batch.py)
  configure_file(atnet/${f} ${ATNET_PYTHON_DIR}/${f} COPYONLY)
endforeach()

set(ATNET_PYTHON_INSTALL_DIR lib/python3/dist-packages CACHE STRING
    "Where cmake --install puts the Python package, relative to the prefix")
install(TARGETS _atnet LIBRARY DESTINATION ${ATNET_PYTHON_INSTALL_DIR}/atnet)
install(FILES atnet/__init__.py atnet/batch.py DESTINATION ${ATNET_PYTHON_INSTALL_DIR}/atnet)
