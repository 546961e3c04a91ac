// Internal to the map service: the viewer's page (viewer/index.html, embedded when built).
#pragma once

#include <string>

namespace atnet::service::detail {

/// The whole page: HTML with its script and style inline (no request leaves the service).
const std::string& viewer_html();

}  // namespace atnet::service::detail
