# The command line: the commands as a library (atnet_cli, also linked by fuzz/fuzz_cli) and the
# binary, which is only main().
add_library(atnet_cli STATIC
  atnet/cli.cpp
  atnet/args.cpp
  atnet/common.cpp
  atnet/commands.cpp
  atnet/cmd_solve.cpp
  atnet/solve_file.cpp
  atnet/cmd_mc.cpp
  atnet/cmd_draw.cpp
  atnet/cmd_plan.cpp
  atnet/cmd_replay.cpp
  atnet/cmd_calibrate.cpp
  atnet/svg.cpp
  atnet/report.cpp
  atnet/reduction_report.cpp
)
target_include_directories(atnet_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/atnet)
target_link_libraries(atnet_cli PUBLIC atnet::graph_io atnet::graph_ceres Threads::Threads)
target_compile_options(atnet_cli PRIVATE ${ATNET_WARNINGS})

add_executable(atnet atnet/main.cpp)
target_link_libraries(atnet PRIVATE atnet_cli)
target_compile_options(atnet PRIVATE ${ATNET_WARNINGS})
install(TARGETS atnet RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
