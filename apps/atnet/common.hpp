// Helpers shared by the subcommands: messages, loading networks, options common to several.
#pragma once

#include <functional>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "args.hpp"
#include "atnet/expected.hpp"
#include "atnet/graph/options.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/graph/uncertainty/trust.hpp"
#include "atnet/io/network_io.hpp"
#include "atnet/tasks/solve_file.hpp"
#include "report.hpp"

namespace atnet::cli {

/// "atnet: MSG" on stderr.
void say(const std::string& msg);
/// Says the message, prints the help to stderr, returns the usage exit code.
int usage_error(const std::string& msg, const char* help);

/// Says the reader's warnings, skipped ATs (the first 10 and a count) and unknown records.
void report_read(const atnet::io::ReadReport& report);

/// Reads a network, reporting warnings and skipped ATs on stderr; nullopt (after saying why)
/// when the file cannot be read or parsed.
std::optional<atnet::io::AnyNetwork> load(const std::string& path, bool skip_bad);

template <class Pose>
std::optional<atnet::graph::FrameId> frame_named(const atnet::graph::Network<Pose>& net,
                                              const std::string& name, const std::string& file) {
  auto f = net.frame_named(name);
  if (!f) return say(file + ": " + f.error().message), std::nullopt;
  return *f;
}

/// --degrees, --json, --confidence, --max-angle-sigma (radians, or degrees under --degrees).
struct Common {
  PrintOptions print;
  bool json = false;
  atnet::graph::TrustOptions trust;
};

/// One JSON object per file on stdout: the object itself for one file, an array for several.
void print_json_per_file(const std::vector<std::string>& objects);

/// "atnet: warning: MSG" on stderr for each.
void say_warnings(const std::vector<std::string>& warnings);
using atnet::tasks::json_warnings;  // a "warnings" key (atnet/tasks/answer_json.hpp)
/// Reads the common options; false (with a.error() or a message said) on bad values.
bool read_common(Args& a, Common& c, std::string& error);

/// The solve's options (--backend, --init, ..., --calibrate, --outliers) are the library's
/// request (atnet/tasks/solve_request.hpp), read by it from the arguments; the "outliers" key is
/// atnet/tasks/solve_file.hpp's.
using atnet::tasks::OutlierReport;
using atnet::tasks::outlier_lines;
using atnet::tasks::SolveRequest;
using atnet::tasks::json_outliers;
using atnet::tasks::solve;
bool read_solve_options(Args& a, SolveRequest& s, std::string& error);
/// `s` plus the names of the request's options with values (for Args).
std::set<std::string> with_solve_options(std::set<std::string> s);
/// `s` plus the request's flags --outliers and --suspect-odometry (--calibrate is added by the
/// commands that calibrate).
std::set<std::string> with_solve_flags(std::set<std::string> s);
/// `s` plus the batch outlier search's options (--outlier-quantile, --outlier-noise), for the
/// commands that run it (not replay, whose online gate is --gate).
std::set<std::string> with_outlier_options(std::set<std::string> s);

/// With --outliers (and not the recursive method, which gates online): `net` becomes the network
/// without its false ATs, at the robust solution's poses (so a later solve starts at the
/// optimum), and the rejected ATs are said on stderr and returned. An Error (exit 1) when the
/// robust solve fails.
template <class Pose>
atnet::Expected<OutlierReport> remove_outliers_in_place(atnet::graph::Network<Pose>& net,
                                                        const SolveRequest& s,
                                                        const std::string& file);

/// With --calibrate: the network's noise models calibrated in place, and one note on stderr of
/// the scales found. A failure (usage: exit 2 for a --groups that matches nothing or an unknown
/// --reference, else exit 1) otherwise.
struct CalibrateFailure {
  std::string message;
  bool usage = false;
};
template <class Pose>
std::optional<CalibrateFailure> calibrate_in_place(atnet::graph::Network<Pose>& net,
                                                   const SolveRequest& s, const std::string& file);

/// The recursive replay's progress line on stderr (when stderr is a terminal and the log has 2,000
/// ATs or more): `step` for replay's after_each (it calls `each` first, if given), `done()`
/// clears the line once something was shown.
template <class Pose>
struct RecursiveProgress {
  std::function<void(atnet::graph::AtId, const atnet::graph::StepReport&,
                     const atnet::graph::RecursiveEstimator<Pose>&)>
      step;
  std::function<void()> done;
};
template <class Pose>
RecursiveProgress<Pose> recursive_progress(
    const atnet::graph::Network<Pose>& net,
    const std::function<void(atnet::graph::AtId, const atnet::graph::StepReport&)>& each = {});

/// The recursive estimator over the network's ATs in log order, then (with `finish`) its final
/// re-linearisation (progress on stderr when it is a terminal).
/// `report` (may be null) receives what happened to the log's sensings; `each` (may be empty)
/// is called after every AT added.
template <class Pose>
atnet::Expected<atnet::graph::RecursiveEstimator<Pose>> recursive_map(
    const atnet::graph::Network<Pose>& net, const SolveRequest& s, bool finish = true,
    atnet::graph::ReplayReport* report = nullptr,
    const std::function<void(atnet::graph::AtId, const atnet::graph::StepReport&)>& each = {});

/// "sensing 'S' (line 12) rejected: d² 14.2 above 9.21 (χ² gate at 0.99); the map is unchanged"
/// for each rejected or unusable sensing of a replay.
std::vector<std::string> rejected_sensings(const atnet::graph::ReplayReport& report, double gate);
using atnet::tasks::json_rejected;  // a "rejected" key of a replay's rejected sensings

using atnet::graph::map_frame;  // (a frame of the recursive map by name: recursive.hpp)

/// Whether stderr is a terminal (progress bars).
bool stderr_is_terminal();

/// Hands memory freed so far back to the system (glibc keeps it per thread's arena otherwise, where
/// another thread cannot reuse it). compare calls it once the global answer's factor is gone,
/// while the recursive replay keeps growing on its own thread.
void return_freed_memory();

}  // namespace atnet::cli
