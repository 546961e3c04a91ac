add_executable(at_bench at_bench.cpp)
target_link_libraries(at_bench PRIVATE atnet::at benchmark::benchmark)

add_executable(graph_bench graph_bench.cpp)
target_link_libraries(graph_bench PRIVATE atnet::graph_io benchmark::benchmark)
target_compile_definitions(graph_bench PRIVATE ATNET_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")

add_executable(estimate_bench estimate_bench.cpp)
target_link_libraries(estimate_bench PRIVATE atnet::graph_ceres atnet::graph_io)
target_compile_definitions(estimate_bench PRIVATE ATNET_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")

add_executable(recursive_bench recursive_bench.cpp)
target_link_libraries(recursive_bench PRIVATE atnet::graph_io)
target_compile_definitions(recursive_bench PRIVATE ATNET_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")

add_executable(query_bench query_bench.cpp)
target_link_libraries(query_bench PRIVATE atnet::graph_io)
target_compile_definitions(query_bench PRIVATE ATNET_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
  ATNET_BINARY="$<TARGET_FILE:atnet>")

add_executable(versus_g2o versus_g2o.cpp)
target_link_libraries(versus_g2o PRIVATE atnet::graph_io)
target_compile_definitions(versus_g2o PRIVATE ATNET_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
  ATNET_BINARY="$<TARGET_FILE:atnet>")
