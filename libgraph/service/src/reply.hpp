// Internal to the map service: replies.
#pragma once

#include <string>

#include "atnet/io/json.hpp"
#include "atnet/service/map_service.hpp"

namespace atnet::service::detail {

inline Reply error_reply(int status, const std::string& message) {
  io::Json j;
  j.begin_object().key("error").value(message).end_object();
  return Reply{status, j.str()};
}

inline Reply json_reply(std::string body) { return Reply{200, std::move(body)}; }

}  // namespace atnet::service::detail
