/// @file
/// @brief A solve as the tools ask for it: the options of `atnet solve` (and of query, compare,
/// replay, plot, calibrate; Python's keywords) read once from their text, checked together, and
/// carried out on a network: calibration of the noise models, the search for false ATs, the
/// estimate with the chosen backend.
///
/// Every face reads its options through read_solve_request(), so the command line and Python
/// accept and refuse exactly the same values with the same messages, each naming an option as
/// that face spells it ("--robust-scale" on the command line, "robust_scale" in Python).
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "atnet/expected.hpp"
#include "atnet/graph/uncertainty/calibrate.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/network/network.hpp"
#include "atnet/graph/options.hpp"
#include "atnet/graph/batch/outliers.hpp"
#include "atnet/graph/recursive/recursive.hpp"

namespace atnet::tasks {

inline graph::RecursiveOptions in_the_steps() {
  graph::RecursiveOptions o;
  o.refactor_aside_nonzeros = -1.0;
  return o;
}

/// What a solve is asked to do.
struct SolveRequest {
  graph::EstimateOptions estimate;    ///< init, algorithm, robust, robust-scale, max-iterations, threads
  /// relinearise-threshold, relinearise-interval, gate. The command line and the service answer
  /// from a whole log replayed at once, where the steps' latency does not matter and the same
  /// answer every run does: their refactorisations are in the steps (never aside).
  graph::RecursiveOptions recursive = in_the_steps();
  graph::Backend backend = graph::Backend::kNative;
  /// The frame held fixed, by name (empty: the estimator's choice, the first frame).
  std::string reference;
  /// The network's noise models calibrated before anything else (graph/uncertainty/calibrate.hpp), the ATs
  /// grouped as `groups` says.
  bool calibrate = false;
  std::string groups = graph::kDefaultGroups;
  /// False ATs found and left out by the robust solve (graph/batch/outliers.hpp) before anything else;
  /// with the recursive method, every loop closure gated online instead
  /// (recursive.gate_loop_closures).
  bool outliers = false;
  graph::OutlierOptions outlier;
  /// How messages about the request name its options (read_solve_request keeps the face's
  /// spelling: "--reference" on the command line); by default the name itself.
  std::function<std::string(const std::string& name)> spelled = [](const std::string& n) {
    return n;
  };
};

/// The options as a face received them, by their names in the command line's spelling without
/// dashes ("robust-scale").
struct GivenOptions {
  /// The text given for an option, nullopt when it was not given.
  std::function<std::optional<std::string>(const std::string& name)> text;
  /// Whether a flag (outliers, suspect-odometry, calibrate) was given.
  std::function<bool(const std::string& name)> flag;
  /// How the face's messages name an option: "--robust-scale" for the command line.
  std::function<std::string(const std::string& name)> spelled;
};

/// The names of the request's options that take a value: backend init algorithm robust
/// robust-scale max-iterations threads reference relinearise-threshold relinearise-interval gate
/// groups.
const std::vector<std::string>& request_options();
/// The names of its flags: outliers suspect-odometry calibrate.
const std::vector<std::string>& request_flags();
/// The options of the batch search for false ATs (outlier-quantile outlier-noise), which the
/// commands that run it take (not replay, whose online gate is the gate option).
const std::vector<std::string>& outlier_search_options();

/// The request the options ask for, or an Error naming the option and what is wrong with it
/// ("--gate must be a probability in (0, 1)", "--groups goes with --calibrate",
/// "option --gate: 'x' is not a number"), the options spelled as `given.spelled` spells them.
/// Options not given keep their defaults.
Expected<SolveRequest> read_solve_request(const GivenOptions& given);

/// The estimator's options with the reference frame found by name; an Error
/// "no frame named 'x' (--reference)" naming the option as the request spells it.
template <class Pose>
Expected<graph::EstimateOptions> estimate_options(
    const graph::Network<Pose>& net, const SolveRequest& request);

/// The estimate with the chosen backend (Ceres when this atnet was built with it).
template <class Pose>
Expected<graph::Estimate<Pose>> solve(const graph::Network<Pose>& net, const SolveRequest& request);

/// The robust solve (graph::estimate_without_outliers) with the request's options.
template <class Pose>
Expected<graph::RobustEstimate<Pose>> solve_robust(
    const graph::Network<Pose>& net, const SolveRequest& request);

/// The ATs a robust solve left out, as the reports name them (by AT and frame name and line).
struct RejectedAt {
  std::string name, from, to;
  int line = 0;
  double chi2 = 0, threshold = 0;
};
struct OutlierReport {
  std::vector<RejectedAt> rejected;
  int judged = 0;   ///< ATs that could be rejected (not trusted odometry)
  int trusted = 0;  ///< odometry taken as known inliers
  bool settled = true;
  double noise_scale = 1.0;  ///< outlier-noise data: the scale of the thresholds
  std::string note;          ///< the search's note (an option it could not follow)
};
/// The report of a robust solve of `net`.
template <class Pose>
OutlierReport outlier_report(const graph::Network<Pose>& net, const graph::RobustEstimate<Pose>& r);

/// The lines a person reads of a robust solve of FILE: "FILE: N false ATs rejected of M judged
/// (K odometry ATs trusted): 'a' (line 12, 3 -> 90, χ² 4410 > 11.34), ..." (the first 10
/// named), and a line more when the kept set did not settle or the search left a note.
std::vector<std::string> outlier_lines(const std::string& file, const OutlierReport& report);

/// `net` becomes the network without its false ATs, at the robust solution's poses (so a later
/// solve starts at the optimum); the report of what was left out. An Error when the robust solve
/// fails.
template <class Pose>
Expected<OutlierReport> remove_outliers(graph::Network<Pose>& net, const SolveRequest& request);

/// The calibration options the request asks for, or an Error when they do not fit the network
/// (groups that match nothing, an unknown reference): a usage error, not a failed computation.
template <class Pose>
Expected<graph::CalibrateOptions> calibrate_options(
    const graph::Network<Pose>& net, const SolveRequest& request);

/// "calibrated: odometry x1.23 loop-closures not estimable (...); 2 AT(s) left out as gross
/// errors": a calibration's scales for a person.
template <class Pose>
std::string calibration_summary(const graph::Calibration<Pose>& c);

/// The calibration the request asks for (nothing, and an empty summary, when it asks for none),
/// in place: `net` with its noise models calibrated, and the summary. On an Error, `*usage` (when
/// given) says whether the request did not fit the network (calibrate_options' Errors) rather
/// than the calibration failing.
struct CalibrationDone {
  std::string summary;
};
template <class Pose>
Expected<CalibrationDone> calibrate_in_place(graph::Network<Pose>& net, const SolveRequest& request, bool* usage);

/// What a network was made ready with before a question (query, compare): the calibration's
/// summary (empty when none was asked) and the ATs left out (when asked).
struct Prepared {
  std::string calibration;
  std::optional<OutlierReport> outliers;
};
/// The calibration the request asks for, then its search for false ATs when it asks for one and
/// `remove_outliers` (not for the recursive method, which gates them online), in place. Errors
/// as calibrate_in_place's (with `*usage`) and remove_outliers'.
template <class Pose>
Expected<Prepared> prepare_in_place(graph::Network<Pose>& net, const SolveRequest& request,
                                    bool remove_outliers, bool* usage);

}  // namespace atnet::tasks
