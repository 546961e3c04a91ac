/// @file
/// @brief The JSON of the tools' answers, written once for every face that gives them (the
/// command line's `--json`, the map service's replies): an AT, a query's answer, the warnings,
/// a replay's rejected sensings.
#pragma once

#include <string>
#include <vector>

#include "atnet/approx_transform.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/io/json.hpp"
#include "atnet/tasks/solve_request.hpp"

namespace atnet::tasks {

/// How an AT is shown: θ in degrees or radians, the confidence of its ellipse.
struct PrintOptions {
  bool degrees = false;
  double confidence = 0.9;
};

/// Adds "mean", "covariance", "sigma" and "ellipse" keys for an AT to an open JSON object.
template <class Pose>
void json_at(io::Json& j, const ApproxTransform<Pose>& a, const PrintOptions& o);

/// A "warnings" key with the list (always present, possibly empty) in an open JSON object.
void json_warnings(io::Json& j, const std::vector<std::string>& warnings);

/// A "rejected" key: [{name line merged polar loop_closure d2 threshold | note}, ...] of the
/// replay's rejected sensings.
void json_rejected(io::Json& j, const graph::ReplayReport& report);

/// One answer of a query, as `atnet query --json` prints it: an object with file from to method,
/// json_at's keys, "ellipsoid" in 3-D, "expression" when not empty, "warnings", "rejected" (the
/// recursive method's replay, when given) and "outliers" (the batch search's, when given).
template <class Pose>
void json_query_answer(io::Json& j, const std::string& file, const std::string& from,
                       const std::string& to, const std::string& method,
                       const ApproxTransform<Pose>& at, const std::string& expression,
                       const std::vector<std::string>& warnings, const PrintOptions& print,
                       const graph::ReplayReport* replayed, const OutlierReport* rejected);

/// Every frame's marginal as `solve --json --covariances` lists them (key "marginals"):
/// [{"frame", "pose" (as a query's mean, radians), "covariance"}, ...].
template <class Pose>
void json_frame_marginals(io::Json& j, const std::vector<graph::FrameMarginal<Pose>>& frames);

}  // namespace atnet::tasks
