/// @file
/// @brief The map service behind HTTP (cpp-httplib): every request handed to
/// MapService::handle, its reply sent back as it is.
#pragma once

#include <memory>
#include <string>

#include "atnet/expected.hpp"
#include "atnet/service/map_service.hpp"

namespace atnet::service {

struct HttpOptions {
  std::string host = "127.0.0.1";  ///< loopback unless told otherwise
  int port = 8080;                 ///< 0: any free port (bound_port() tells which)
  int threads = 16;                ///< requests answered at once
};

class HttpServer {
 public:
  /// Binds the address; an Error says why it cannot (in use, not an address).
  static Expected<std::unique_ptr<HttpServer>> bind(const MapService& service,
                                                    const HttpOptions& options);
  int bound_port() const;
  /// Serves until stop() (from another thread or a signal handler's thread).
  Status run();
  void stop();
  ~HttpServer();
  struct Impl;

 private:
  explicit HttpServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace atnet::service
