/// @file
/// @brief The library's version, the one number of the build (CMake's project version), for the
/// command line's --version, Python's atnet.__version__ and programs built on atnet.
#pragma once

namespace atnet {

/// "MAJOR.MINOR.PATCH".
const char* version();

}  // namespace atnet
