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
  src/version.cpp
)
add_library(atnet::at ALIAS at)
target_include_directories(at PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                     $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(at PUBLIC Eigen3::Eigen)
# The headers need C++20 (std::numbers, std::span, concepts): a consumer gets it with the target.
target_compile_features(at PUBLIC cxx_std_20)
# The one version number: the project's (CMakeLists.txt), compiled into version.cpp only.
set_source_files_properties(src/version.cpp PROPERTIES COMPILE_DEFINITIONS ATNET_VERSION="${PROJECT_VERSION}")
target_compile_options(at PRIVATE ${ATNET_WARNINGS})
