#include "atnet/service/map_service.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>

#include "atnet/io/network_io.hpp"
#include "atnet/version.hpp"
#include "reply.hpp"
#include "served_map.hpp"
#include "viewer.hpp"

namespace atnet::service {

using detail::AnyMap;
using detail::error_reply;
using detail::json_reply;

struct MapService::Impl {
  ServiceOptions options;
  std::vector<std::unique_ptr<AnyMap>> maps;  // fixed once open
  std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();

  const AnyMap* find(const std::string& name) const {
    for (const auto& m : maps)
      if (m->name() == name) return m.get();
    return nullptr;
  }
  AnyMap* find(const std::string& name) {
    return const_cast<AnyMap*>(static_cast<const Impl*>(this)->find(name));
  }
  Reply route(const Request& r);
};

MapService::MapService(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
MapService::~MapService() = default;

std::size_t MapService::max_body() const { return impl_->options.max_body; }

std::vector<std::string> MapService::names() const {
  std::vector<std::string> out;
  for (const auto& m : impl_->maps) out.push_back(m->name());
  return out;
}

namespace {
std::string preparation(const ServiceOptions& o);
void sync_parent(const std::string& path) {
  const auto parent = std::filesystem::absolute(path).parent_path();
  const int fd = ::open(parent.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}
}  // namespace

Expected<std::unique_ptr<MapService>> MapService::open(
    const std::vector<std::string>& files, const ServiceOptions& options,
    const std::function<void(const std::string&)>& note, bool* usage) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  auto said = [usage](bool u) {
    if (usage) *usage = u;
  };
  said(true);
  if (files.empty()) return Error{"no maps to serve"};
  if (options.state_dir) {
    std::error_code ec;
    const bool made = std::filesystem::create_directories(*options.state_dir, ec);
    if (ec) return Error{*options.state_dir + ": cannot create the state folder: " + ec.message()};
    if (made) sync_parent(*options.state_dir);  // (the new folder's name on disk too)
  }
  for (const auto& file : files) {
    said(true);  // (the file's problems are the caller's; open_map says otherwise for its own)
    const std::string name = std::filesystem::path(file).stem().string();
    if (impl->find(name)) {
      return Error{file + ": a second map named '" + name +
                   "' (a map's name is its file's name without the extension)"};
    }
    io::ReadOptions ro;
    ro.skip_bad_ats = options.skip_bad;
    auto text = io::read_file(file);  // (once: the bytes parsed are the bytes fingerprinted)
    if (!text) return Error{text.error().message};
    auto loaded = io::parse_network(text.value(), file, ro);
    if (!loaded) return Error{loaded.error().message};
    std::optional<Journal::Opened> journal;
    if (options.state_dir) {
      // The journal belongs to this file's content and to how the map was prepared from it:
      // its header names the map, the file's fingerprint and the preparing options.
      char fp[17];
      std::snprintf(fp, sizeof fp, "%016llx", static_cast<unsigned long long>(fnv1a(text.value())));
      io::Json h;
      h.begin_object().key("atnet_journal").value(1).key("map").value(name);
      h.key("file_bytes").value(text->size()).key("file_fnv1a").value(std::string(fp));
      h.key("prepared").value(preparation(options));
      const std::string header = h.end_object().str();
      auto j = Journal::open((std::filesystem::path(*options.state_dir) / (name + ".journal")).string(),
                             header);
      if (!j) return Error{j.error().message};
      journal.emplace(std::move(j).value());
    }
    auto m = std::visit(
        [&](auto& l) {
          for (const auto& n : io::read_notes(l.report))
            if (note) note(n);
          return detail::open_map(name, file, std::move(l.network), impl->options, std::move(journal),
                                  note, usage);
        },
        *loaded);
    if (!m) return Error{m.error().message};
    impl->maps.push_back(std::move(m).value());
  }
  said(false);
  return std::unique_ptr<MapService>(new MapService(std::move(impl)));
}

namespace {

// What shapes the map a journal's ATs are replayed onto, beside the file: the reader's and the
// preparation's options, and the gate the additions passed.
std::string preparation(const ServiceOptions& o) {
  const auto& s = o.solve;
  std::string p = std::string("skip_bad=") + (o.skip_bad ? "1" : "0");
  p += " calibrate=" + std::string(s.calibrate ? s.groups : "no");
  p += " outliers=" + std::string(s.outliers ? io::fmt(s.outlier.probability, 17) +
                                                   (s.outlier.trust_odometry ? "" : ",suspect-odometry")
                                             : "no");
  p += " gate=" + io::fmt(s.recursive.gate_probability, 17);
  p += " gate_loop_closures=" + std::string(s.recursive.gate_loop_closures ? "1" : "0");
  p += " reference=" + s.reference;
  return p;
}

std::vector<std::string> split_path(const std::string& path) {
  std::vector<std::string> out;
  std::size_t at = 0;
  while (at < path.size()) {
    std::size_t next = path.find('/', at);
    if (next == std::string::npos) next = path.size();
    if (next > at) out.push_back(path.substr(at, next - at));
    at = next + 1;
  }
  return out;
}

Expected<nlohmann::json> parse_body(const std::string& body) {
  try {
    return nlohmann::json::parse(body);
  } catch (const nlohmann::json::parse_error& e) {
    std::string what = e.what();
    if (auto p = what.find("] "); p != std::string::npos) what = what.substr(p + 2);
    return Error{"the body is not JSON: " + what};
  } catch (const nlohmann::json::exception& e) {  // (a number past a double's range)
    std::string what = e.what();
    if (auto p = what.find("] "); p != std::string::npos) what = what.substr(p + 2);
    return Error{"a number in the body is out of range: " + what};
  }
}

std::optional<std::string> param(const Request& r, const std::string& key) {
  auto it = r.query.find(key);
  if (it == r.query.end()) return std::nullopt;
  return it->second;
}

}  // namespace

Reply MapService::handle(const Request& request) const {
  try {
    return impl_->route(request);
  } catch (const std::bad_alloc&) {
    return error_reply(503, "out of memory answering the request");
  } catch (const std::exception& e) {
    // (a bug: the request handler's errors are values; the map is unchanged by a throw before
    // it was changed, and the reply says what happened)
    return error_reply(500, std::string("internal error: ") + e.what());
  }
}

Reply MapService::Impl::route(const Request& r) {
  if (r.body.size() > options.max_body) {
    return error_reply(413, "the body has " + std::to_string(r.body.size()) + " bytes; at most " +
                                std::to_string(options.max_body) + " are taken");
  }
  const auto parts = split_path(r.path);
  const bool get = r.method == "GET" || r.method == "HEAD", post = r.method == "POST";
  auto only = [&](bool ok, const char* allowed) -> std::optional<Reply> {
    if (ok) return std::nullopt;
    return error_reply(405, r.path + " takes " + allowed + ", not " + r.method);
  };
  if (parts.empty()) {
    if (auto e = only(get, "GET")) return *e;
    return Reply{200, detail::viewer_html(), "text/html; charset=utf-8"};
  }
  if (parts.size() == 1 && parts[0] == "health") {
    if (auto e = only(get, "GET")) return *e;
    io::Json j;
    j.begin_object().key("status").value("ok").key("maps").value(maps.size());
    j.key("uptime_seconds")
        .value(std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count());
    return json_reply(j.end_object().str());
  }
  if (parts.size() == 1 && parts[0] == "version") {
    if (auto e = only(get, "GET")) return *e;
    io::Json j;
    j.begin_object().key("name").value("atnet").key("version").value(atnet::version());
    return json_reply(j.end_object().str());
  }
  if (parts[0] != "maps" || parts.size() > 3) return error_reply(404, "no such path: " + r.path);
  if (parts.size() == 1) {
    if (auto e = only(get, "GET")) return *e;
    io::Json j;
    j.begin_array();
    for (const auto& m : maps) j.value(m->name());
    return json_reply(j.end_array().str());
  }
  AnyMap* map = find(parts[1]);
  if (!map) return error_reply(404, "no map named '" + parts[1] + "'");
  if (auto broken = map->refused_if_broken()) return *broken;
  if (parts.size() == 2) {
    if (auto e = only(get, "GET")) return *e;
    return map->summary();
  }
  const std::string& what = parts[2];
  if (post && !options.token.empty() && r.token != options.token)
    return error_reply(401, "writes need the service's token (Authorization: Bearer TOKEN)");
  // degrees= and confidence=, as the command line's --degrees and --confidence
  tasks::PrintOptions print;
  if (auto d = param(r, "degrees")) {
    if (*d != "0" && *d != "1" && *d != "true" && *d != "false")
      return error_reply(400, "degrees must be 1 or 0 (true or false), not '" + *d + "'");
    print.degrees = *d == "1" || *d == "true";
  }
  if (auto c = param(r, "confidence")) {
    auto v = graph::parse_number_option("confidence", *c);
    if (!v || !(*v > 0.0 && *v < 1.0))
      return error_reply(400, "confidence must be a number in (0, 1), not '" + *c + "'");
    print.confidence = *v;
  }
  auto pair_of = [&](detail::FramePairs& pairs) -> std::optional<Reply> {
    auto from = param(r, "from"), to = param(r, "to");
    if (!from || !to) return error_reply(400, what + " needs from=FRAME and to=FRAME");
    pairs.push_back({*from, *to});
    return std::nullopt;
  };
  if (what == "reduce") {
    if (auto e = only(get, "GET")) return *e;
    detail::FramePairs pairs;
    if (auto e = pair_of(pairs)) return *e;
    auto strategy = graph::parse_option<graph::ReduceStrategy>("strategy", param(r, "strategy").value_or("auto"));
    if (!strategy) return error_reply(400, strategy.error().message);
    const auto steps = param(r, "steps").value_or("0");
    if (steps != "0" && steps != "1") return error_reply(400, "steps must be 1 or 0, not '" + steps + "'");
    return map->reduce(pairs[0].first, pairs[0].second, *strategy, steps == "1", print);
  }
  if (what == "compare") {
    if (auto e = only(get, "GET")) return *e;
    detail::FramePairs pairs;
    if (auto e = pair_of(pairs)) return *e;
    // The Monte Carlo row: as compare's default (2000 draws or 3 s), within limits a service
    // keeps (100000 draws, 60 s).
    std::size_t samples = 2000;
    double seconds = 3.0;
    std::uint64_t seed = 1;
    if (auto t = param(r, "samples")) {
      auto v = graph::parse_number_option("samples", *t);
      if (!v || !(*v >= 0 && *v <= 100000) || *v != std::floor(*v))
        return error_reply(400, "samples must be a whole number from 0 to 100000, not '" + *t + "'");
      samples = static_cast<std::size_t>(*v);
    }
    if (auto t = param(r, "seconds")) {
      auto v = graph::parse_number_option("seconds", *t);
      if (!v || !(*v > 0 && *v <= 60))
        return error_reply(400, "seconds must be a number in (0, 60], not '" + *t + "'");
      seconds = *v;
    }
    if (auto t = param(r, "seed")) {
      auto v = graph::parse_number_option("seed", *t);
      if (!v || !(*v >= 0 && *v < 9e15) || *v != std::floor(*v))
        return error_reply(400, "seed must be a non-negative whole number, not '" + *t + "'");
      seed = static_cast<std::uint64_t>(*v);
    }
    return map->compare(pairs[0].first, pairs[0].second, samples, seconds, seed, print);
  }
  if (what == "relative") {
    if (auto e = only(get || post, "GET or POST")) return *e;
    auto method = graph::parse_option<graph::QueryMethod>("method", param(r, "method").value_or("global"));
    if (!method) return error_reply(400, method.error().message);
    detail::FramePairs pairs;
    if (get) {
      if (auto e = pair_of(pairs)) return *e;
      return map->relative(pairs, false, *method, print);
    }
    auto body = parse_body(r.body);
    if (!body) return error_reply(400, body.error().message);
    if (!body->is_array() || body->empty())
      return error_reply(400, "POST relative takes a list of [from, to] pairs");
    for (std::size_t k = 0; k < body->size(); ++k) {
      const auto& p = (*body)[k];
      if (!p.is_array() || p.size() != 2 || !p[0].is_string() || !p[1].is_string())
        return error_reply(400, "pair " + std::to_string(k + 1) + " is not [\"from\", \"to\"]");
      pairs.push_back({p[0].get<std::string>(), p[1].get<std::string>()});
    }
    return map->relative(pairs, true, *method, print);
  }
  if (what == "frames") {
    if (auto e = only(get, "GET")) return *e;
    return map->frames();
  }
  if (what == "view") {
    if (auto e = only(get, "GET")) return *e;
    return map->view();
  }
  if (what == "solve") {
    if (auto e = only(post, "POST")) return *e;
    return map->solve();
  }
  if (what == "ats") {
    if (auto e = only(post, "POST")) return *e;
    auto body = parse_body(r.body);
    if (!body) return error_reply(400, body.error().message);
    return map->add(*body);
  }
  return error_reply(404, "no such path: " + r.path);
}

}  // namespace atnet::service
