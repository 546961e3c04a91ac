// The reducer's options on the command line (--strategy, --minimise, --verbose) and how a
// reduction is reported (one summary line, the steps with --verbose, JSON keys), for reduce,
// compare and info.
#pragma once

#include <set>
#include <string>
#include <vector>

#include "args.hpp"
#include "atnet/graph/reduce/reduce.hpp"
#include "atnet/tasks/study_json.hpp"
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

// The expression shown, the summary line and the JSON of a reduction are the library's.
using atnet::tasks::json_reduce_answer;
using atnet::tasks::json_reduction;
using atnet::tasks::reduction_summary;
using atnet::tasks::shown_expression;

}  // namespace atnet::cli
