/// @file
/// @brief When an answer that is numerically fine should not be trusted, said in words: an
/// angular standard deviation past the small-error range of first-order propagation (the paper's
/// Section 6.3), a final χ² implausible for its degrees of freedom (a local minimum or a wrong
/// noise model), an estimator stopped at its iteration limit.
///
/// The default angular limit, 8°, comes from this project's Monte Carlo of compounded chains
/// (tests/graph/uncertainty/trust_test.cpp repeats it; 20,000 draws each): while the answer's own σθ stays
/// at 8° or below, the first-order 95% region holds at least 93.4% of the samples in chains of
/// up to 10 steps and 92.1% at 20; at 16° it holds 87.6% (5 steps), 81.4% (10) and 73.6% (20).
#pragma once

#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include "atnet/approx_transform.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/network/network.hpp"

namespace atnet::graph {

struct TrustOptions {
  /// An answer whose angular standard deviation (θ; in 3-D the largest rotation component)
  /// exceeds this, in radians, gets a warning.
  double max_angle_sigma = 8.0 * std::numbers::pi / 180.0;
  /// A final χ² above this quantile of the χ² distribution with the solution's degrees of
  /// freedom gets a warning.
  double chi2_probability = 0.999;
};

/// The number of scalar measurements that carry information (each AT's information rank)
/// minus the free frames' parameters: the degrees of freedom of the solution's χ².
template <class Pose>
int degrees_of_freedom(const Network<Pose>& network, const Estimate<Pose>& estimate);

/// Warnings about one answer: its angular uncertainty (`what` names it, e.g. "399 relative to 0").
template <class Pose>
std::vector<std::string> answer_warnings(const ApproxTransform<Pose>& answer,
                                         const std::string& what, const TrustOptions& options = {});

/// The warning for an estimate that stopped at its iteration limit (not an optimum), or none.
template <class Pose>
std::optional<std::string> stop_warning(const Estimate<Pose>& estimate);

/// Warnings about a solution: χ² against its degrees of freedom, the iteration limit.
template <class Pose>
std::vector<std::string> solution_warnings(const Network<Pose>& network,
                                           const Estimate<Pose>& estimate,
                                           const TrustOptions& options = {});

}  // namespace atnet::graph
