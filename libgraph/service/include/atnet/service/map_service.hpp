/// @file
/// @brief The map service: networks kept loaded and solved between questions, answering
/// requests in the keys of the command line's `--json` (`atnet serve` puts it behind HTTP:
/// atnet/service/http.hpp).
///
/// Each map is a network read from a file. It is held twice: solved by the batch estimator
/// (with its marginals, factored once), and as the recursive estimator after the whole log
/// (re-linearised, so both start at the same optimum). Additions go to the recursive estimator
/// as a robot's would: an AT that reaches a new frame is a motion, an AT between known frames a
/// sensing through the paper's χ² gate (Section 6.2) — a rejected one is reported and changes
/// nothing. The batch solution is re-solved for the first question that needs it after an
/// addition (or on request), so every answer includes every accepted AT.
///
/// Requests are method, path, query parameters and a body; replies a status and a JSON body:
///
///     GET  /health                              {"status":"ok","maps":N,"uptime_seconds":s}
///     GET  /version                             {"name":"atnet","version":"…"}
///     GET  /maps                                ["M3500", …] (a map's name: its file's, less
///                                               the extension)
///     GET  /maps/NAME                           the map's summary
///     GET  /maps/NAME/relative?from=A&to=B[&method=M][&degrees=1][&confidence=P]
///                                               the object `atnet query FILE A B --json` prints
///     POST /maps/NAME/relative   [[A,B], …]     the list `query --pairs` prints
///     GET  /maps/NAME/frames                    every frame's pose and marginal covariance
///     GET  /maps/NAME/reduce?from=A&to=B[&strategy=S][&steps=1]
///                                               the object `atnet reduce FILE A B --json` prints
///     GET  /maps/NAME/compare?from=A&to=B[&samples=N][&seconds=S][&seed=K]
///                                               the object `atnet compare FILE A B --json` prints
///     POST /maps/NAME/ats        {name from to mean covariance [gate]} or a list of them
///                                               (range_bearing instead of mean: a range-bearing
///                                               sensing; consecutive sensings of one relation
///                                               gated each, merged, gated again)
///                                               each one's step (motion, measurement, sensing:
///                                               applied, d2, threshold)
///     POST /maps/NAME/solve                     re-solves now; the solve's summary
///     GET  /maps/NAME/view                      what the viewer draws
///
/// Bad requests get a 4xx and {"error": message}: 400 malformed (JSON, fields, values), 401 a
/// write without the token, 404 an unknown map, frame or path, 405 a method the path does not
/// take, 413 a body past the limit, 422 a request the estimator cannot answer (a singular
/// network); the map is unchanged by any of them. `handle` may be called from many threads at
/// once: readers of the batch solution run side by side, the recursive estimator is used by
/// one request at a time, and a reader sees the map before or after an addition, never during.
///
/// With a state folder, every accepted AT is appended to the map's journal (journal.hpp) and on
/// disk before its reply; opening the service again replays the journals.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "atnet/expected.hpp"
#include "atnet/tasks/solve_request.hpp"

namespace atnet::service {

struct Request {
  std::string method;  ///< GET, POST, …
  std::string path;    ///< /maps/M3500/relative
  std::map<std::string, std::string> query;
  std::string body;
  /// The bearer token the request carries (Authorization: Bearer …), if any.
  std::optional<std::string> token;
};

struct Reply {
  int status = 200;
  std::string body;
  std::string content_type = "application/json";
};

struct ServiceOptions {
  tasks::SolveRequest solve;  ///< how each map is prepared and solved (the solve's options)
  bool skip_bad = false;      ///< read files skipping bad ATs
  /// Where the journals are kept (created if missing); none: additions live in memory only.
  std::optional<std::string> state_dir;
  /// When not empty, POST requests must carry it.
  std::string token;
  std::size_t max_body = std::size_t{1} << 20;  ///< bytes; a larger body is refused (413)
};

class MapService {
 public:
  /// Reads, prepares and solves each file and replays its journal. `note` (may be empty) is
  /// told what happens, for a person ("M3500: 3500 frames, 5453 ATs, solved in 0.04 s"). An
  /// Error names the file (or journal) and the problem; `*usage` says whether it is the
  /// caller's input (a bad file, two files of one name) rather than a failed computation.
  static Expected<std::unique_ptr<MapService>> open(
      const std::vector<std::string>& files, const ServiceOptions& options,
      const std::function<void(const std::string&)>& note = {}, bool* usage = nullptr);

  /// Answers one request (any thread).
  Reply handle(const Request& request) const;

  std::vector<std::string> names() const;
  std::size_t max_body() const;

  ~MapService();
  struct Impl;

 private:
  explicit MapService(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace atnet::service
