/// @file
/// @brief Calibrating a log's noise models: variance-component estimation of one scale factor per
/// group of ATs (the true covariance of an AT of group g is s_g times its declared covariance).
///
/// Förstner's iteration (Helmert-type variance components): at the optimum of the network
/// weighted with the current scales, each group's estimate is ŝ_g = Ω_g / r_g, where
/// Ω_g = Σ eᵢᵀ Wᵢ eᵢ over the group's ATs (g2o's error, weighted as the estimator weights it) and
/// r_g = Σ rᵢ is the group's redundancy, rᵢ = dᵢ − tr(Wᵢ Jᵢ Σ Jᵢᵀ) with Σ the joint marginal of
/// the AT's two frames (Jᵢ the error's Jacobian). The redundancies add up to the degrees of
/// freedom; the scales are multiplied by ŝ_g and the network solved again until every ŝ_g is 1
/// within a tolerance. Unlike χ²/dof per group, this credits each group only with the
/// redundancy it actually has (odometry in a log with few loops has little). The estimates'
/// covariance is 2 H⁻¹ with Helmert's matrix H_gh = tr(W_g Q W_h Q) (Q the residuals'
/// covariance; its traces estimated with random probes through the factor), so group g's scale
/// has ν_g = 1/(H⁻¹)_gg effective degrees of freedom and the 95% interval
/// [s ν / χ²₀.₉₇₅(ν), s ν / χ²₀.₀₂₅(ν)] (ν = r_g for groups that share no redundancy). A group
/// without redundancy (every AT a bridge, as in a tree) is not estimable, nor is one whose
/// estimate runs to zero (its redundancy vanishing with it: the log cannot separate its noise
/// from the other groups'); such a group keeps its declared noise and the others are estimated
/// with it fixed.
///
/// Wrong loop closures: after each convergence every AT is tested by data snooping, Tᵢ =
/// eᵢᵀ Qᵢ⁺ eᵢ with Qᵢ = Wᵢ⁻¹ − Jᵢ Σ Jᵢᵀ the covariance of its residual under the current scales,
/// against the χ² quantile with rank(Qᵢ) degrees of freedom at 1 − (1 − p)/m for m ATs (so that
/// every correct AT passes with probability p, `outlier_probability`). The AT with the
/// largest flagged T (with every flagged one within a factor 2 of it) is excluded from the
/// estimation and the scales re-estimated, until none is flagged. Excluded ATs are named in the
/// result; they stay in the calibrated network with their group's scale. An AT without
/// redundancy cannot be tested (and is never excluded, so the network stays connected).
#pragma once

#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "atnet/expected.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/network/network.hpp"

namespace atnet::graph {

/// The default grouping: odometry (an AT between frames consecutive in file order) and loop
/// closures (all others).
inline constexpr const char* kDefaultGroups = "odometry=consecutive;loop-closures=rest";

/// A named group of ATs.
struct AtGroup {
  std::string name;
  std::string rule;
  std::vector<AtId> ats;
};

/// Groups from a specification "NAME=RULE;NAME=RULE;...", each AT in the first group whose rule
/// matches it. Rules: `consecutive` (frames consecutive in file order), `distance<=N`,
/// `distance>=N` (|i − j| of the frames' numeric names, g2o/TORO ids; of their file order when a
/// name is not a number), `tag:TAG` (the record's tag, e.g. tag:EDGE_SE2), `name:GLOB` (the AT's
/// name, * and ? wildcards: native files), `kind:sensing` or `kind:at`, and `rest` (every AT no
/// other group took). ATs in no group keep their declared noise. Errors: a malformed item, an
/// unknown rule, a name used twice, a group that matches no AT.
template <class Pose>
Expected<std::vector<AtGroup>> at_groups(const Network<Pose>& network, const std::string& spec);

struct CalibrateOptions {
  std::string groups = kDefaultGroups;
  /// The estimator's options for every solve (the start, the gauge; a robust loss is not used:
  /// it would change what the residuals mean).
  EstimateOptions estimate;
  int max_iterations = 50;     ///< of the scale iteration, per exclusion round
  double tolerance = 1e-4;     ///< converged when every ŝ_g is within this of 1
  bool exclude_outliers = true;
  double outlier_probability = 0.999;  ///< that no correct AT is excluded (family-wise)
  int max_excluded = 50;       ///< at most this many ATs excluded as gross errors
  /// Called after every scale iteration with the current scales (progress display).
  std::function<void(int iteration, const std::vector<double>& scales)> on_iteration;
};

struct GroupCalibration {
  std::string name, rule;
  int ats = 0;
  double redundancy = 0.0;
  /// The degrees of freedom of the scale's distribution, 2 s²/Var(s) from the Helmert matrix:
  /// r_g when the groups do not share redundancy, fewer when they do.
  double effective_dof = 0.0;
  bool estimable = false;  ///< false: scale stays 1 and ci95 is NaN; `note` says why
  std::string note;
  double scale = 1.0;
  double ci95_low = std::numeric_limits<double>::quiet_NaN();
  double ci95_high = std::numeric_limits<double>::quiet_NaN();
};

template <class Pose>
struct Calibration {
  std::vector<GroupCalibration> groups;
  /// The input network with every AT of an estimable group's covariance scaled by its scale
  /// (and its file information divided by it): write it, or solve it.
  Network<Pose> network;
  double chi2_before = 0.0;  ///< at the optimum with the declared noise
  double chi2_after = 0.0;   ///< at the optimum with the calibrated noise, excluded ATs left out
  int dof = 0;               ///< of chi2_after
  int iterations = 0;        ///< scale iterations in all
  bool converged = false;
  int uncalibrated = 0;      ///< ATs in no group
  /// ATs excluded as gross errors: "NAME (FROM -> TO, line L): T 523.1 above 16.27".
  std::vector<std::string> excluded;
  /// max_excluded ATs were left out and more failed the test: the log's errors are heavier-
  /// tailed than Gaussian, and the scales describe its core.
  bool exclusion_limit_reached = false;
};

/// Calibrates the network's noise models. Errors: a bad group specification, a network the
/// estimator cannot solve, a network without angular error (its covariances are singular).
template <class Pose>
Expected<Calibration<Pose>> calibrate(const Network<Pose>& network,
                                      const CalibrateOptions& options = {});

}  // namespace atnet::graph
