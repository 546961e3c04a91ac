# A program built on an installed atnet, as a downstream project would build it (the package
# test configures it with CMAKE_PREFIX_PATH set to an install prefix).
cmake_minimum_required(VERSION 3.25)
project(atnet_consumer LANGUAGES CXX)
# No C++ standard set here: atnet's targets carry C++20 themselves.
find_package(atnet CONFIG REQUIRED)
add_executable(relative main.cpp)
target_link_libraries(relative PRIVATE atnet::atnet)
