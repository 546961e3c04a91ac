/// @file
/// @brief The unscented transform of a function of independent ATs: the paper's "higher
/// moments" question answered by deterministic sampling instead of first-order propagation.
///
/// The stacked input perturbation (dimension n = Σ dᵢ) gets the 2n + 1 sigma points of
/// Julier and Uhlmann's scaled transform: the means, and each input's mean moved by
/// ±√(n + λ) times a column of its covariance's square root, λ = α²(n + κ) − n. The function is
/// evaluated at every point; the result's mean is the weighted mean on the manifold (iterated
/// from the central point) and its covariance the weighted outer products of the points'
/// perturbations about it, in the pose's own convention. Exact for linear functions; for
/// compounding it keeps the second-order terms first order drops (the curved "banana" of an
/// odometry chain with large angular error), at the cost of 2n + 1 evaluations — cheap for
/// chains.
#pragma once

#include <functional>
#include <span>
#include <vector>

#include "atnet/approx_transform.hpp"

namespace atnet {

/// The defaults were chosen against Monte Carlo on chains with 5° of angular error per step
/// (tests/at/unscented_test.cpp): α = 0.5, β = 0 halves first order's covariance error there
/// (7.5% → 4%) and cuts its mean error 40-fold, where the common α = 1, β = 2 makes the
/// covariance worse than first order (the central point's extra weight overstates the spread).
struct UnscentedOptions {
  double alpha = 0.5;  ///< spread of the sigma points: at ±α√(n + κ) standard deviations
  double beta = 0.0;   ///< extra weight of the central point in the covariance
  double kappa = 0.0;
};

/// The unscented transform of f over independent inputs (f receives one pose per input).
template <class Pose>
ApproxTransform<Pose> unscented(std::span<const ApproxTransform<Pose>> inputs,
                                const std::function<Pose(std::span<const Pose>)>& f,
                                const UnscentedOptions& options = {});

/// a₁ ⊕ … ⊕ aₙ by the unscented transform (compare compound_chain, first order). With
/// `reversed` (one flag per AT, or empty), a flagged AT enters as its reversal aᵢ^R — reversed
/// inside the transform, so the reversal's nonlinearity is carried too.
template <class Pose>
ApproxTransform<Pose> unscented_compound_chain(std::span<const ApproxTransform<Pose>> chain,
                                               const UnscentedOptions& options = {},
                                               const std::vector<bool>& reversed = {});

}  // namespace atnet
