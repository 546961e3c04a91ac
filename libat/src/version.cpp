#include "atnet/version.hpp"

#ifndef ATNET_VERSION
#error "ATNET_VERSION is set by libat/CMakeLists.txt from the project's version"
#endif

namespace atnet {

const char* version() { return ATNET_VERSION; }

}  // namespace atnet
