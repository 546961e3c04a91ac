#include "atnet/service/http.hpp"

#include <httplib.h>

#include "atnet/io/json.hpp"

#include <sys/socket.h>

#include <algorithm>
#include <memory>

namespace atnet::service {

struct HttpServer::Impl {
  const MapService* service = nullptr;
  httplib::Server server;
  int port = 0;
};

HttpServer::HttpServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
HttpServer::~HttpServer() = default;
int HttpServer::bound_port() const { return impl_->port; }
void HttpServer::stop() { impl_->server.stop(); }

Expected<std::unique_ptr<HttpServer>> HttpServer::bind(const MapService& service,
                                                       const HttpOptions& options) {
  auto impl = std::make_unique<Impl>();
  impl->service = &service;
  const int threads = std::max(1, options.threads);
  impl->server.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  // On a loopback address, the requests a browser could be tricked into sending are refused: a
  // Host that is not this machine's (a DNS-rebinding page reading the maps), and a write whose
  // Origin is another site (a page posting ATs; curl and scripts send no Origin).
  const bool loopback = options.host == "127.0.0.1" || options.host == "localhost" || options.host == "::1";
  auto answer = [svc = &service, loopback](const httplib::Request& req, httplib::Response& res) {
    const std::string host = req.get_header_value("Host");
    auto refuse = [&res](const std::string& msg) {
      io::Json j;
      j.begin_object().key("error").value(msg).end_object();
      res.status = 403;
      res.set_content(j.str(), "application/json");
    };
    if (loopback) {
      std::string name = host;
      if (!name.empty() && name.front() == '[') {
        name = name.substr(0, name.find(']') + 1);
      } else if (auto colon = name.find(':'); colon != std::string::npos) {
        name = name.substr(0, colon);
      }
      if (name != "127.0.0.1" && name != "localhost" && name != "[::1]") {
        return refuse("the Host '" + host + "' is not this machine (a page rebinding its name to it?): "
                      "a service on a loopback address answers requests to 127.0.0.1, localhost or [::1]");
      }
    }
    if (req.method != "GET" && req.method != "HEAD" && req.has_header("Origin") &&
        req.get_header_value("Origin") != "http://" + host) {
      return refuse("a write from another origin (" + req.get_header_value("Origin") +
                    ") is refused: a web page elsewhere cannot change the maps");
    }
    Request r;
    r.method = req.method;
    r.path = req.path;
    for (const auto& [k, v] : req.params) r.query.emplace(k, v);  // (the first of a repeated key)
    r.body = req.body;
    if (req.has_header("Authorization")) {
      const std::string a = req.get_header_value("Authorization");
      const std::string bearer = "Bearer ";
      if (a.compare(0, bearer.size(), bearer) == 0) r.token = a.substr(bearer.size());
    }
    const Reply reply = svc->handle(r);
    res.status = reply.status;
    res.set_content(reply.body, reply.content_type.c_str());
  };
  // Every path and method goes to the service, which routes (and refuses) them itself.
  const char* all = R"(/.*)";
  impl->server.Get(all, answer);
  impl->server.Post(all, answer);
  impl->server.Put(all, answer);
  impl->server.Delete(all, answer);
  impl->server.Patch(all, answer);
  impl->server.Options(all, answer);
  impl->server.set_payload_max_length(service.max_body());
  // Replies go out at once: with Nagle's algorithm a small reply waited for the client's delayed
  // acknowledgement, 40 ms a request (measured: bench/serve_bench).
  impl->server.set_tcp_nodelay(true);
  // A connection serves 100 requests (the library's default closed it after 5, and clients
  // reconnected all the time) and then makes room: each holds one of the pool's threads while it
  // lives, so more clients than threads take turns.
  impl->server.set_keep_alive_max_count(100);
  // The listening socket: SO_REUSEADDR only (the library's default also set SO_REUSEPORT, so a
  // second service on a port in use started and shared it silently), kept to widen its backlog
  // below.
  auto listening = std::make_shared<int>(-1);
  impl->server.set_socket_options([listening](socket_t sock) {
    int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    *listening = sock;
  });
  // httplib's own refusals (a body past the limit, a malformed request line) in the service's
  // form.
  impl->server.set_error_handler([](const httplib::Request&, httplib::Response& res) {
    if (!res.body.empty()) return;
    std::string msg =
        res.status == 413 ? "the body is larger than the service takes (--max-body)"
        : res.status == 400
            ? "the HTTP request could not be read (malformed, or a POST without a Content-Length: "
              "curl -d '' sends an empty body)"
            : "the request was refused (HTTP " + std::to_string(res.status) + ")";
    res.set_content("{\"error\":\"" + msg + "\"}", "application/json");
  });
  if (options.port == 0) {
    impl->port = impl->server.bind_to_any_port(options.host);
    if (impl->port < 0) return Error{"cannot listen on " + options.host + " (any port)"};
  } else {
    if (!impl->server.bind_to_port(options.host, options.port))
      return Error{"cannot listen on " + options.host + ":" + std::to_string(options.port) +
                   " (in use, or not an address of this machine)"};
    impl->port = options.port;
  }
  // The library listens with a backlog of 5: 16 clients connecting at once lost SYNs and waited
  // a second for their retransmission. Listening again on a listening socket sets its backlog.
  if (*listening >= 0) ::listen(*listening, 1024);
  return std::unique_ptr<HttpServer>(new HttpServer(std::move(impl)));
}

Status HttpServer::run() {
  if (!impl_->server.listen_after_bind()) return Error{"the server stopped listening"};
  return {};
}

}  // namespace atnet::service
