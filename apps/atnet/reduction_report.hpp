// The reducer's options on the command line (--strategy, --minimise, --verbose) and how a
// reduction is reported (one summary line, the steps with --verbose, JSON keys), for reduce,
// compare and info.
#pragma once

#include <set>
#include <string>
#include <vector>

#include "args.hpp"
#include "atnet/graph/reduce/reduce.hpp"
#include "report.hpp"

namespace atnet::cli {

struct ReduceArgs {
  atnet::graph::ReduceStrategy strategy = atnet::graph::ReduceStrategy::kAuto;
  std::vector<std::string> minimise;  ///< component names, checked per dimension
  bool verbose = false;
  bool consistent_delta_y = false;  ///< --delta-y-means consistent
};

/// `s` plus --strategy, --minimise and --delta-y-means (the flag --verbose goes with the flags).
std::set<std::string> with_reduce_options(std::set<std::string> s);
bool read_reduce_args(Args& a, ReduceArgs& r, std::string& error);

/// The library's options for a dimension; an Error for an unknown component name.
template <class Pose>
atnet::Expected<atnet::graph::ReduceOptions> reduce_options(const ReduceArgs& r);

/// The expression for people: whole when `verbose`, else the first 300 characters and a count.
std::string shown_expression(const std::string& expression, bool verbose);

/// "12 series, 3 parallel, 1 Delta-Y and 2 deletion steps; deleted 2 ATs: D; E^R" (the first 10
/// deleted unless `all`).
template <class Pose>
std::string reduction_summary(const atnet::graph::Reduction<Pose>& red, bool all);

/// Keys kind, strategy, delta_y_means, steps {series parallel delta_y deletions deletion_rounds
/// clipped delta_y_one_pass}, deleted, used, pruned.
template <class Pose>
void json_reduction(Json& j, const atnet::graph::Reduction<Pose>& red,
                    atnet::graph::ReduceStrategy strategy, bool consistent_delta_y);

}  // namespace atnet::cli
