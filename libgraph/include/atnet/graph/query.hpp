/// @file
/// @brief The question the project exists for — where is frame B relative to frame A, and how
/// sure are we? — answered for many pairs at once by any method (QueryMethod, options.hpp):
///
/// - global: the batch estimator's solution and its marginals (the joint marginal of the two
///   frames, cross-covariance included), every pair from one factorisation;
/// - reduce: the series-parallel reducer (Section 5; Delta-Y and deletion where needed), with
///   the expression it evaluated;
/// - recursive: the recursive estimator after the whole log in file order (the paper's sensing
///   gate applied to the log's sensings), then re-linearised;
/// - unscented: the unscented transform along the chain of ATs that joins the frames (an Error
///   where they are not joined by a chain).
///
/// Each answer carries its warnings (trust.hpp): the solution's, which every answer shares, then
/// its own (an angular error past the small-error range).
#pragma once

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "atnet/approx_transform.hpp"
#include "atnet/expected.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/network/network.hpp"
#include "atnet/graph/options.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/graph/uncertainty/trust.hpp"

namespace atnet::graph {

template <class Pose>
struct QueryOptions {
  QueryMethod method = QueryMethod::kGlobal;
  /// The batch solve (global), and the recursive method's final re-linearisation (its
  /// max_iterations).
  EstimateOptions estimate;
  RecursiveOptions recursive;  ///< the recursive method's map
  TrustOptions trust;
  /// global: the batch solve; empty: graph::estimate. (The command line passes the Ceres
  /// backend here.)
  std::function<Expected<Estimate<Pose>>(const Network<Pose>&, const EstimateOptions&)> solve;
  /// recursive: called after every AT of the replay (progress), may be empty.
  std::function<void(AtId, const StepReport&, const RecursiveEstimator<Pose>&)> after_each;
};

template <class Pose>
struct QueryAnswer {
  FrameId from = -1, to = -1;
  ApproxTransform<Pose> at;  ///< `to` relative to `from`
  /// reduce: the reducer's expression (A^R ⊕ B) ⊗ C …; unscented: the chain A ⊕ B^R …; else
  /// empty.
  std::string expression;
  std::vector<std::string> warnings;  ///< the solution's, then this answer's own
};

template <class Pose>
struct QueryResult {
  std::vector<QueryAnswer<Pose>> answers;      ///< in the order asked
  std::vector<std::string> solution_warnings;  ///< the part of each answer's warnings all share
  ReplayReport replayed;                       ///< recursive: what happened to the log's sensings
};

/// The AT of each pair's `to` relative to its `from` (frames of `network`). An Error names the
/// pair's frames or the method's reason (a singular network, frames in different components, no
/// chain for the unscented method, a frame no AT reaches in log order for the recursive one).
template <class Pose>
Expected<QueryResult<Pose>> query(const Network<Pose>& network,
                                  const std::vector<std::pair<FrameId, FrameId>>& pairs,
                                  const QueryOptions<Pose>& options = {});

}  // namespace atnet::graph
