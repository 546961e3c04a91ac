/// @file
/// @brief Does first order describe the whole distribution? A Monte Carlo sample of a relation
/// against its first-order AT, in all its dimensions (3 in 2-D, 6 in 3-D), part by part.
///
/// With δₖ = sampleₖ ⊟ first-order mean (the pose's own perturbation) and C the first-order
/// covariance, three parts are tested:
/// - the mean: the sample mean of δ in first-order standard deviations, N m̂ᵀ C⁻¹ m̂ against
///   χ²(d);
/// - the covariance, entry by entry: the sampled variances as ratios to first order, and the
///   correlations' differences, each against its standard error from the samples' fourth moments;
/// - the shape: the squared Mahalanobis distances d²ₖ = δₖᵀ C⁻¹ δₖ against χ²(d) — the share of
///   samples inside the first-order 50%, 90%, 95% and 99% regions, and the Kolmogorov-Smirnov
///   distance of their distribution. A failure that lives in the x–θ coupling (the crescent of
///   Fig. 5) shows here even when every variance is right.
/// A part fails when its deviation is both significant (beyond 4 standard errors, or the 0.1%
/// level for χ² and KS) and material (a mean off by 0.2σ, a variance by 10%, a correlation by
/// 0.1, a coverage by 2 points): with 10⁵ samples a 1% variance error is significant but
/// harmless.
#pragma once

#include <span>
#include <string>
#include <vector>

#include "atnet/approx_transform.hpp"

namespace atnet {

template <class Pose>
struct FirstOrderTest {
  std::size_t samples = 0;
  typename Pose::Tangent mean_offset_sigmas;  ///< m̂ᵢ / √Cᵢᵢ
  double mean_chi2 = 0.0;                     ///< N m̂ᵀ C⁻¹ m̂, χ²(d) if first order is right
  typename Pose::Tangent variance_ratio;      ///< sampled / first-order, per component
  typename Pose::Jacobian correlation_difference;  ///< sampled − first-order correlations
  typename Pose::Covariance sampled_covariance;    ///< of δ, about its mean
  /// The share of samples inside the first-order region of these probabilities.
  std::vector<double> probabilities{0.5, 0.9, 0.95, 0.99};
  std::vector<double> coverage;
  double ks_distance = 0.0;  ///< sup |F_samples(d²) − F_χ²(d)(d²)|
  double mean_nees = 0.0;    ///< the mean of d², d if first order is right
  /// Every failing part, in words ("θ's variance is 2.31 times first order's"); empty: first
  /// order describes the sample.
  std::vector<std::string> failures;
  bool passed() const { return failures.empty(); }
};

/// Tests first order against samples of the same relation (at least 10). Component names in
/// messages: x y θ; x y z φx φy φz.
template <class Pose>
FirstOrderTest<Pose> test_first_order(const ApproxTransform<Pose>& first_order,
                                      std::span<const Pose> samples);

}  // namespace atnet
