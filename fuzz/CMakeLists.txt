# libFuzzer targets (clang only): cmake -DCMAKE_CXX_COMPILER=clang++ -DATNET_FUZZ=ON
#   fuzz_read       every reader and the writers
#   fuzz_query      a query on a parsed network (reducer, global and recursive estimators)
#   fuzz_reduce     the reducer's strategies between frames picked by the input
#   fuzz_recursive  the recursive estimator fed one AT at a time
#   fuzz_cli        the command line run in-process (needs ATNET_BUILD_APPS)
#   fuzz_service    the map service's request handler, on the project's small logs
set(ATNET_FUZZ_TARGETS fuzz_read fuzz_query fuzz_reduce fuzz_recursive)
foreach(target ${ATNET_FUZZ_TARGETS})
  add_executable(${target} ${target}.cpp)
  target_link_libraries(${target} PRIVATE atnet::graph_io)
endforeach()
add_executable(fuzz_service fuzz_service.cpp)
target_link_libraries(fuzz_service PRIVATE atnet::service nlohmann_json::nlohmann_json)
target_compile_definitions(fuzz_service PRIVATE ATNET_DATA_DIR="${PROJECT_SOURCE_DIR}/data"
                                                 ATNET_FUZZ_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
list(APPEND ATNET_FUZZ_TARGETS fuzz_service)
if(TARGET atnet_cli)
  add_executable(fuzz_cli fuzz_cli.cpp)
  target_link_libraries(fuzz_cli PRIVATE atnet_cli)
  list(APPEND ATNET_FUZZ_TARGETS fuzz_cli)
endif()
foreach(target ${ATNET_FUZZ_TARGETS})
  target_compile_options(${target} PRIVATE -fsanitize=fuzzer)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
