# libgraph: networks of ATs and the algorithms on them (no I/O).
add_library(graph
  # the network of ATs and its measurement model
  src/network/network.cpp
  src/network/noise.cpp
  src/network/residual.cpp
  src/network/simulate.cpp
  # the series-parallel reducer (Section 5)
  src/reduce/reduce.cpp
  src/reduce/blocks.cpp
  src/reduce/delta_y.cpp
  # the factorisations (internal): block Cholesky, fixed and incremental, their orderings
  src/factor/ordering.cpp
  src/factor/fixed_block_cholesky.cpp
  src/factor/block_kernels.cpp
  src/factor/incremental_cholesky.cpp
  src/factor/factor_inverse.cpp
  # the batch solve: the global-frame estimator, its solutions, false ATs
  src/batch/estimate.cpp
  src/batch/start.cpp
  src/batch/solution.cpp
  src/batch/outliers.cpp
  # the certificate of global optimality (the isotropic problem, SE-Sync's)
  src/certify/certify.cpp
  # the recursive estimator and the sensing procedure (Section 6)
  src/recursive/recursive.cpp
  src/recursive/sensing_procedure.cpp
  src/recursive/replay.cpp
  # uncertainty: marginals, calibration, trust, Monte Carlo
  src/uncertainty/marginals.cpp
  src/uncertainty/calibrate.cpp
  src/uncertainty/trust.cpp
  src/uncertainty/network_monte_carlo.cpp
  # the faces: option words, the query, the chain, the compare study
  src/options.cpp
  src/query.cpp
  src/chain.cpp
  src/compare.cpp
)
add_library(atnet::graph ALIAS graph)
target_include_directories(graph PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                        $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# (the internal headers by their room: "factor/ordering.hpp", "batch/problem.hpp")
target_include_directories(graph PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
include(cmake/atnet-cholmod.cmake)
if(NOT TARGET atnet::cholmod)
  message(FATAL_ERROR "SuiteSparse's CHOLMOD not found (cholmod.h, libcholmod): install libsuitesparse-dev")
endif()
target_link_libraries(graph PUBLIC atnet::at PRIVATE atnet::cholmod Threads::Threads)
target_compile_options(graph PRIVATE ${ATNET_WARNINGS})
# The internal headers (src/: the factorisations, the ordering, the kernels, the problem's
# plumbing) are not installed; the project's own tests and benchmarks reach them through this
# target, never through atnet::graph.
add_library(graph_internals INTERFACE)
add_library(atnet::graph_internals ALIAS graph_internals)
target_include_directories(graph_internals INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(graph_internals INTERFACE atnet::graph)

# libgraph/io: the file formats (the only part of the libraries that touches files).
add_library(graph_io io/src/reader.cpp io/src/writer.cpp io/src/json.cpp)
target_include_directories(graph_io PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/io/src)
add_library(atnet::graph_io ALIAS graph_io)
target_include_directories(graph_io PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/io/include>
                                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(graph_io PUBLIC atnet::graph)
target_compile_options(graph_io PRIVATE ${ATNET_WARNINGS})

# libgraph/ceres: the same problem through Ceres (the independent cross-check backend), built
# when Ceres is found; the core libraries and the command line do not need it.
find_package(Ceres QUIET)
if(Ceres_FOUND)
  set(ATNET_HAVE_CERES ON PARENT_SCOPE)
  set(ATNET_HAVE_CERES ON)
  add_library(graph_ceres ceres/src/ceres_backend.cpp)
  add_library(atnet::graph_ceres ALIAS graph_ceres)
  target_include_directories(graph_ceres PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/ceres/include>
                                                $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(graph_ceres PUBLIC atnet::graph PRIVATE Ceres::ceres)
  target_compile_options(graph_ceres PRIVATE ${ATNET_WARNINGS})
else()
  set(ATNET_HAVE_CERES OFF PARENT_SCOPE)
  set(ATNET_HAVE_CERES OFF)
  message(STATUS "Ceres not found: the Ceres backend (atnet::graph_ceres, --backend ceres) is left out")
endif()

# libgraph/tasks: what the tools do, as library calls: the solve request (the options of solve,
# query, compare, ... read once, with the backend chosen: Ceres when built) and one file solved
# and reported as `atnet solve` does it. Prints nothing; touches files through graph_io.
add_library(graph_tasks tasks/src/solve_request.cpp tasks/src/solve_file.cpp tasks/src/answer_json.cpp
                        tasks/src/study_json.cpp)
add_library(atnet::graph_tasks ALIAS graph_tasks)
target_include_directories(graph_tasks PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/tasks/include>
                                              $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(graph_tasks PUBLIC atnet::graph_io)
if(ATNET_HAVE_CERES)
  target_link_libraries(graph_tasks PRIVATE atnet::graph_ceres)
  target_compile_definitions(graph_tasks PRIVATE ATNET_HAVE_CERES=1)
endif()
target_compile_options(graph_tasks PRIVATE ${ATNET_WARNINGS})

# libgraph/service: the map service (atnet serve): maps kept solved between requests, answered
# in the command line's JSON keys, with a journal on disk and the viewer's page; request bodies
# read with nlohmann-json. service_http puts it behind HTTP (cpp-httplib, Debian's shared
# library, whose compile definitions come with it from pkg-config; both found at the top).
set(ATNET_VIEWER_SOURCE ${CMAKE_CURRENT_BINARY_DIR}/service/viewer_page.cpp)
add_custom_command(OUTPUT ${ATNET_VIEWER_SOURCE}
  COMMAND ${CMAKE_COMMAND} -DINPUT=${CMAKE_CURRENT_SOURCE_DIR}/service/viewer/index.html
          -DOUTPUT=${ATNET_VIEWER_SOURCE} -P ${CMAKE_CURRENT_SOURCE_DIR}/service/embed.cmake
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/service/viewer/index.html ${CMAKE_CURRENT_SOURCE_DIR}/service/embed.cmake
  COMMENT "Embedding the viewer's page")
add_library(graph_service service/src/map_service.cpp service/src/served_map.cpp
                          service/src/at_record.cpp service/src/journal.cpp ${ATNET_VIEWER_SOURCE})
add_library(atnet::service ALIAS graph_service)
target_include_directories(graph_service PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/service/include>
                                         PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/service/src)
target_link_libraries(graph_service PUBLIC atnet::graph_tasks PRIVATE nlohmann_json::nlohmann_json Threads::Threads)
target_compile_options(graph_service PRIVATE ${ATNET_WARNINGS})
add_library(graph_service_http service/src/http.cpp)
add_library(atnet::service_http ALIAS graph_service_http)
target_link_libraries(graph_service_http PUBLIC atnet::service PRIVATE PkgConfig::CPPHTTPLIB Threads::Threads)
target_compile_options(graph_service_http PRIVATE ${ATNET_WARNINGS})

# atnet::atnet: everything (<atnet/atnet.hpp>, and the Ceres backend when built) for programs
# built on atnet.
add_library(atnet_all INTERFACE)
add_library(atnet::atnet ALIAS atnet_all)
target_link_libraries(atnet_all INTERFACE atnet::graph_tasks)
if(ATNET_HAVE_CERES)
  target_link_libraries(atnet_all INTERFACE atnet::graph_ceres)
endif()
set_target_properties(atnet_all PROPERTIES EXPORT_NAME atnet)

# The installed package: headers under include/atnet, the libraries, and a CMake config package
# (lib/cmake/atnet) that finds Eigen, CHOLMOD and (when the backend was built) Ceres itself.
set(atnet_installed at graph graph_io graph_tasks atnet_all)
set(atnet_header_dirs ${PROJECT_SOURCE_DIR}/libat/include ${CMAKE_CURRENT_SOURCE_DIR}/include
                      ${CMAKE_CURRENT_SOURCE_DIR}/io/include ${CMAKE_CURRENT_SOURCE_DIR}/tasks/include)
if(ATNET_HAVE_CERES)
  list(APPEND atnet_installed graph_ceres)
  list(APPEND atnet_header_dirs ${CMAKE_CURRENT_SOURCE_DIR}/ceres/include)
endif()
install(TARGETS ${atnet_installed} EXPORT atnetTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
foreach(dir ${atnet_header_dirs})
  install(DIRECTORY ${dir}/atnet DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endforeach()
set(ATNET_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/atnet)
install(EXPORT atnetTargets NAMESPACE atnet:: DESTINATION ${ATNET_CMAKE_DIR})
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/atnetConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/atnetConfig.cmake INSTALL_DESTINATION ${ATNET_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/atnetConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/atnetConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/atnetConfigVersion.cmake
              cmake/atnet-cholmod.cmake
        DESTINATION ${ATNET_CMAKE_DIR})
