add_executable(at_bench at_bench.cpp)
target_link_libraries(at_bench PRIVATE atnet::at benchmark::benchmark)
