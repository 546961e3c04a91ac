// libFuzzer target: the map service's request handler (atnet/service/map_service.hpp), as HTTP
// would hand it a request. The input's first line is "METHOD PATH[?k=v&k=v...]", the rest the
// body. Each input is asked of a service freshly opened on the project's Wheatstone bridge
// (data/fig3.atn) and a small 3-D log (fuzz/data/cube.g2o). Whatever the request: the reply is never a 5xx (the
// handler's errors are values, an internal error is a bug), its body is JSON (the viewer's page
// aside), and a refused request leaves every map as it was.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "atnet/service/map_service.hpp"

namespace {

using atnet::service::MapService;
using atnet::service::Request;

std::unique_ptr<MapService> open_service() {
  atnet::service::ServiceOptions o;
  o.max_body = 4096;
  auto s = MapService::open({ATNET_DATA_DIR "/fig3.atn", ATNET_FUZZ_DATA_DIR "/cube.g2o"}, o);
  if (!s) {
    std::fprintf(stderr, "fuzz_service: %s\n", s.error().message.c_str());
    std::abort();
  }
  return std::move(s).value();
}

std::string unescape(std::string_view s) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size()) {
      out += static_cast<char>(std::strtol(std::string(s.substr(i + 1, 2)).c_str(), nullptr, 16));
      i += 2;
    } else {
      out += s[i] == '+' ? ' ' : s[i];
    }
  }
  return out;
}

Request parse(std::string_view in) {
  Request r;
  const std::size_t nl = in.find('\n');
  const std::string_view first = in.substr(0, nl);
  r.body = nl == std::string_view::npos ? "" : std::string(in.substr(nl + 1));
  const std::size_t sp = first.find(' ');
  r.method = std::string(first.substr(0, sp));
  std::string_view target = sp == std::string_view::npos ? "/" : first.substr(sp + 1);
  const std::size_t q = target.find('?');
  r.path = unescape(target.substr(0, q));
  if (q != std::string_view::npos) {
    std::string_view rest = target.substr(q + 1);
    while (!rest.empty()) {
      const std::size_t amp = rest.find('&');
      const std::string_view kv = rest.substr(0, amp);
      const std::size_t eq = kv.find('=');
      r.query.emplace(unescape(kv.substr(0, eq)), eq == std::string_view::npos ? "" : unescape(kv.substr(eq + 1)));
      if (amp == std::string_view::npos) break;
      rest = rest.substr(amp + 1);
    }
  }
  return r;
}

std::string state(const MapService& s) {
  std::string out;
  for (const auto& name : s.names()) {
    out += s.handle(Request{"GET", "/maps/" + name, {}, "", std::nullopt}).body;
    out += s.handle(Request{"GET", "/maps/" + name + "/frames", {}, "", std::nullopt}).body;
  }
  return out;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size > 8192) return 0;
  auto service = open_service();
  const Request r = parse(std::string_view(reinterpret_cast<const char*>(data), size));
  const std::string before = state(*service);
  const auto reply = service->handle(r);
  if (reply.status >= 500 || reply.status < 200) {
    std::fprintf(stderr, "fuzz_service: %d for %s %s: %s\n", reply.status, r.method.c_str(),
                 r.path.c_str(), reply.body.c_str());
    std::abort();
  }
  if (reply.content_type == "application/json" &&
      nlohmann::json::parse(reply.body, nullptr, false).is_discarded()) {
    std::fprintf(stderr, "fuzz_service: the reply is not JSON: %s\n", reply.body.c_str());
    std::abort();
  }
  if (reply.status >= 400 && state(*service) != before) {
    std::fprintf(stderr, "fuzz_service: a refused request (%d) changed a map\n", reply.status);
    std::abort();
  }
  return 0;
}
