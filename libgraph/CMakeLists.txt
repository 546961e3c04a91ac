# libgraph: networks of ATs and the algorithms on them (no I/O).
add_library(graph
  src/network.cpp
  src/noise.cpp
  src/reduce.cpp
)
add_library(atnet::graph ALIAS graph)
target_include_directories(graph PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(graph PUBLIC atnet::at)
target_compile_options(graph PRIVATE ${ATNET_WARNINGS})

# libgraph/io: the file formats (the only part of the libraries that touches files).
add_library(graph_io io/src/network_io.cpp)
add_library(atnet::graph_io ALIAS graph_io)
target_include_directories(graph_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/io/include)
target_link_libraries(graph_io PUBLIC atnet::graph)
target_compile_options(graph_io PRIVATE ${ATNET_WARNINGS})
