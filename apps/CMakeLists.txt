add_executable(atnet
  atnet/main.cpp
  atnet/args.cpp
  atnet/common.cpp
  atnet/commands.cpp
  atnet/cmd_solve.cpp
  atnet/cmd_mc.cpp
  atnet/cmd_draw.cpp
  atnet/cmd_plan.cpp
  atnet/svg.cpp
  atnet/report.cpp
)
target_link_libraries(atnet PRIVATE atnet::graph_io atnet::graph_ceres Threads::Threads)
target_compile_options(atnet PRIVATE ${ATNET_WARNINGS})
