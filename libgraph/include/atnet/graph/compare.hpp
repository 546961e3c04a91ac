/// @file
/// @brief The study of `atnet compare`: the AT between two frames by every method the project
/// has, side by side, each measured against the global estimate.
///
/// The rows, in order: global (the batch estimator's joint marginal); reduce (the reducer with the
/// options' strategy), and where it matters the reducer's other answers — the other kind of
/// Delta-Y sides when Delta-Y was used, and with the auto strategy deletion alone (after Delta-Y)
/// or Delta-Y alone (after a deletion); recursive online (the file's ATs one at a time in log
/// order, as a robot has it) and recursive (after its final re-linearisation); monte carlo (the
/// sample moments of Section 6.3's redraws, when draws are asked). The recursive replay runs on
/// a thread of its own while the global and reduced answers are computed.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "atnet/approx_transform.hpp"
#include "atnet/expected.hpp"
#include "atnet/first_order_test.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/network/network.hpp"
#include "atnet/graph/uncertainty/network_monte_carlo.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/graph/reduce/reduce.hpp"
#include "atnet/graph/uncertainty/trust.hpp"

namespace atnet::graph {

template <class Pose>
struct CompareOptions {
  EstimateOptions estimate;    ///< the global solve (and each Monte Carlo draw's)
  RecursiveOptions recursive;  ///< the recursive rows' map
  ReduceOptions reduce;        ///< the reduce row's strategy, minimised components, Delta-Y sides
  TrustOptions trust;
  /// The Monte Carlo row: its draws, time budget and seed (answer is always the global
  /// estimator's); max_draws 0 (the default here) leaves the row out.
  NetworkMonteCarloOptions monte_carlo = [] {
    NetworkMonteCarloOptions none;
    none.max_draws = 0;
    return none;
  }();
  /// The batch solve; empty: graph::estimate. (The command line passes the Ceres backend here.)
  std::function<Expected<Estimate<Pose>>(const Network<Pose>&, const EstimateOptions&)> solve;
  /// Called after every AT of the recursive replay (progress), from the replay's thread; may be
  /// empty.
  std::function<void(AtId, const StepReport&, const RecursiveEstimator<Pose>&)> after_each;
  /// Called once the global answer is computed and its factor freed (the command line hands the
  /// freed memory back to the system there); may be empty.
  std::function<void()> after_global;
};

template <class Pose>
struct CompareRow {
  /// "global", "reduce (auto)", "reduce (auto, consistent Delta-Y)", "reduce (delete)",
  /// "reduce (delta-y)", "recursive online", "recursive", "monte carlo".
  std::string method;
  std::optional<ApproxTransform<Pose>> at;  ///< none: the method gave no answer (see note)
  /// Why there is no answer; or what the answer is (the recursive rows' state, the draws made).
  /// Empty for the reduce rows with an answer, which carry their reduction instead.
  std::string note;
  std::optional<Reduction<Pose>> reduction;  ///< the reduce rows' answer, with its expression
  /// With an answer: the Mahalanobis distance of its mean from the global mean in the global
  /// covariance, and ‖C − C_global‖ / ‖C_global‖ (Frobenius).
  double mahalanobis_to_global = 0.0;
  double covariance_relative_difference = 0.0;
};

template <class Pose>
struct Comparison {
  std::vector<CompareRow<Pose>> rows;
  /// The global solution's, the recursive re-linearisation's, each answer's own (an angular error
  /// past the small-error range), and the first-order test's verdict when it fails.
  std::vector<std::string> warnings;
  std::optional<NetworkMonteCarlo<Pose>> monte_carlo;  ///< the draws, when asked (and run)
  /// The global answer against the Monte Carlo sample in all dimensions (10 draws or more).
  std::optional<FirstOrderTest<Pose>> first_order_test;
};

/// The study for `to` relative to `from`. An Error only when the global answer fails (every
/// other method's failure is its row's note).
template <class Pose>
Expected<Comparison<Pose>> compare(const Network<Pose>& network, FrameId from, FrameId to,
                                   const CompareOptions<Pose>& options = {});

}  // namespace atnet::graph
