add_executable(atnet
  atnet/main.cpp
  atnet/args.cpp
  atnet/commands.cpp
  atnet/report.cpp
)
target_link_libraries(atnet PRIVATE atnet::graph_io)
target_compile_options(atnet PRIVATE ${ATNET_WARNINGS})
