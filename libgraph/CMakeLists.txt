# libgraph: networks of ATs and the algorithms on them (no I/O).
add_library(graph
  src/network.cpp
  src/noise.cpp
  src/reduce.cpp
  src/residual.cpp
  src/block_cholesky.cpp
  src/estimate.cpp
  src/marginals.cpp
  src/recursive.cpp
  src/simulate.cpp
  src/trust.cpp
  src/network_monte_carlo.cpp
  src/solution.cpp
)
add_library(atnet::graph ALIAS graph)
target_include_directories(graph PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
target_include_directories(graph PRIVATE ${CHOLMOD_INCLUDE_DIR})
target_link_libraries(graph PUBLIC atnet::at PRIVATE ${CHOLMOD_LIBRARY})
target_compile_options(graph PRIVATE ${ATNET_WARNINGS})

# libgraph/io: the file formats (the only part of the libraries that touches files).
add_library(graph_io io/src/network_io.cpp)
add_library(atnet::graph_io ALIAS graph_io)
target_include_directories(graph_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/io/include)
target_link_libraries(graph_io PUBLIC atnet::graph)
target_compile_options(graph_io PRIVATE ${ATNET_WARNINGS})

# libgraph/ceres: the same problem through Ceres (the independent cross-check backend).
find_package(Ceres REQUIRED)
add_library(graph_ceres ceres/src/ceres_backend.cpp)
add_library(atnet::graph_ceres ALIAS graph_ceres)
target_include_directories(graph_ceres PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/ceres/include)
target_link_libraries(graph_ceres PUBLIC atnet::graph PRIVATE Ceres::ceres)
target_compile_options(graph_ceres PRIVATE ${ATNET_WARNINGS})

# atnet::atnet: everything (<atnet/atnet.hpp> and the Ceres backend) for programs built on atnet.
add_library(atnet_all INTERFACE)
add_library(atnet::atnet ALIAS atnet_all)
target_link_libraries(atnet_all INTERFACE atnet::graph_io atnet::graph_ceres)
