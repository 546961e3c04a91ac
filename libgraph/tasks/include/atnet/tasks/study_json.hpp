/// @file
/// @brief The JSON (and the short texts inside it) of the studies: a reduction as `atnet reduce
/// --json` gives it, and the comparison of methods as `atnet compare --json` gives it, written
/// once for the command line and the map service.
#pragma once

#include <string>
#include <vector>

#include "atnet/first_order_test.hpp"
#include "atnet/graph/compare.hpp"
#include "atnet/graph/reduce/reduce.hpp"
#include "atnet/io/json.hpp"
#include "atnet/tasks/answer_json.hpp"
#include "atnet/tasks/solve_request.hpp"

namespace atnet::tasks {

/// A reducer's expression for people: whole when `verbose`, else its first 300 bytes (no UTF-8
/// character cut) and its length.
std::string shown_expression(const std::string& expression, bool verbose);

/// "12 series, 3 parallel, 1 Delta-Y and 2 deletion steps; deleted 2 ATs: D; E^R" (the first
/// 10 deleted, each shortened, unless `all`).
template <class Pose>
std::string reduction_summary(const graph::Reduction<Pose>& red, bool all);

/// Keys kind, strategy, delta_y_means, steps {series parallel delta_y deletions deletion_rounds
/// clipped delta_y_one_pass}, deleted, used, pruned, in an open object.
template <class Pose>
void json_reduction(io::Json& j, const graph::Reduction<Pose>& red, graph::ReduceStrategy strategy,
                    bool consistent_delta_y);

/// The object `atnet reduce FILE FROM TO --json` prints: file from to method warnings, json_at's
/// keys, expression expression_ascii, json_reduction's, and with `steps` the step_log.
template <class Pose>
void json_reduce_answer(io::Json& j, const std::string& file, const std::string& from,
                        const std::string& to, const graph::Reduction<Pose>& red,
                        const std::vector<std::string>& warnings, const PrintOptions& print,
                        graph::ReduceStrategy strategy, bool consistent_delta_y, bool steps);

/// A "first_order_test" key: {passed failures coverage{50 90 95 99} mean_nees ks_distance
/// variance_ratio sampled_covariance}.
template <class Pose>
void json_first_order_test(io::Json& j, const FirstOrderTest<Pose>& t);

/// A comparison row's note for people: the reducer's rows say their (shown) expression and steps.
template <class Pose>
std::string compare_note(const graph::CompareRow<Pose>& row);

/// The object `atnet compare FILE FROM TO --json` prints: file from to warnings, outliers (when
/// given), methods [{method, json_at's keys, mahalanobis_to_global,
/// covariance_relative_difference, note | error, and for the Monte Carlo row draws failed_draws
/// seconds first_order_test}].
template <class Pose>
void json_comparison(io::Json& j, const std::string& file, const std::string& from,
                     const std::string& to, const graph::Comparison<Pose>& study,
                     const PrintOptions& print, const OutlierReport* rejected);

}  // namespace atnet::tasks
