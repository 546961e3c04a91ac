add_library(at
  src/so3.cpp
  src/pose2.cpp
  src/pose3.cpp
  src/approx_transform.cpp
  src/at_kernels.cpp
  src/covariance.cpp
  src/gaussian.cpp
  src/polar.cpp
  src/rpy.cpp
  src/monte_carlo.cpp
  src/first_order_test.cpp
  src/unscented.cpp
  src/sensing.cpp
)
add_library(atnet::at ALIAS at)
target_include_directories(at PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                     $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(at PUBLIC Eigen3::Eigen)
target_compile_options(at PRIVATE ${ATNET_WARNINGS})
