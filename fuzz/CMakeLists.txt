# libFuzzer targets (clang only): cmake -DCMAKE_CXX_COMPILER=clang++ -DATNET_FUZZ=ON
foreach(target fuzz_read fuzz_query)
  add_executable(${target} ${target}.cpp)
  target_link_libraries(${target} PRIVATE atnet::graph_io)
  target_compile_options(${target} PRIVATE -fsanitize=fuzzer)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
