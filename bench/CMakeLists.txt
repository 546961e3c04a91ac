add_executable(at_bench at_bench.cpp)
target_link_libraries(at_bench PRIVATE atnet::at benchmark::benchmark)

add_executable(graph_bench graph_bench.cpp)
target_link_libraries(graph_bench PRIVATE atnet::graph_io benchmark::benchmark)
target_compile_definitions(graph_bench PRIVATE ATNET_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")

if(ATNET_HAVE_CERES)  # (against Ceres)
  add_executable(estimate_bench estimate_bench.cpp)
  target_link_libraries(estimate_bench PRIVATE atnet::graph_ceres atnet::graph_io)
  target_compile_definitions(estimate_bench PRIVATE ATNET_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
endif()

add_executable(recursive_bench recursive_bench.cpp)
target_link_libraries(recursive_bench PRIVATE atnet::graph_io bench_child_process)
target_compile_definitions(recursive_bench PRIVATE ATNET_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")

add_executable(query_bench query_bench.cpp)
target_link_libraries(query_bench PRIVATE atnet::graph_io)
target_compile_definitions(query_bench PRIVATE ATNET_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
  ATNET_BINARY="$<TARGET_FILE:atnet>")

# Whole-process measurement of child programs (time, peak memory, output).
add_library(bench_child_process STATIC child_process.cpp)
target_link_libraries(bench_child_process PUBLIC atnet::graph_io)

add_executable(versus_g2o versus_g2o.cpp)
target_link_libraries(versus_g2o PRIVATE atnet::graph_io bench_child_process)
target_compile_definitions(versus_g2o PRIVATE ATNET_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
  ATNET_BINARY="$<TARGET_FILE:atnet>")

add_executable(scale_bench scale_bench.cpp)
target_link_libraries(scale_bench PRIVATE atnet::graph_io bench_child_process)
target_compile_definitions(scale_bench PRIVATE ATNET_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
  ATNET_BINARY="$<TARGET_FILE:atnet>")

add_executable(outlier_bench outlier_bench.cpp)
target_link_libraries(outlier_bench PRIVATE atnet::graph_io bench_child_process)
target_compile_definitions(outlier_bench PRIVATE ATNET_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")

# The map service (atnet serve) under 16 concurrent clients, against one atnet query process per
# pair; adding ATs to a served map against the recursive estimator's own step.
add_executable(serve_bench serve_bench.cpp)
target_link_libraries(serve_bench PRIVATE atnet::graph_io bench_child_process PkgConfig::CPPHTTPLIB Threads::Threads)
target_compile_definitions(serve_bench PRIVATE ATNET_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
  ATNET_BINARY="$<TARGET_FILE:atnet>")

# The certificate of global optimality beside atnet's own batch solve of each standard log.
add_executable(certify_bench certify_bench.cpp)
target_link_libraries(certify_bench PRIVATE atnet::graph_io bench_child_process)
target_compile_definitions(certify_bench PRIVATE ATNET_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
