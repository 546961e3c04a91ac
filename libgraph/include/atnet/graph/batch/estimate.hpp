/// @file
/// @brief The paper's proposed general method: the global-frame stacked-state estimator.
///
/// Every frame's pose relative to the reference (gauge) frames is one block of the stacked state;
/// every AT is a measurement of the relation between two blocks. The batch form here is sparse
/// nonlinear least squares — Gauss-Newton or Levenberg-Marquardt with analytic Jacobians, the
/// normal equations assembled block-sparse and factored by the project's block Cholesky (one
/// dense block per frame) in one fill-reducing ordering (AMD on the frames' blocks) for all
/// iterations. The error of an AT is g2o's (residual.hpp) weighted by the file's own
/// information matrix, so the reported χ² equals g2o's on g2o files; ATs given with covariances
/// (native files) are weighted by the equivalent information (noise.hpp).
///
/// Networks without angular error (every AT's rotation exactly known) are linear in the
/// translations: the rotations follow exactly from a spanning tree (checked around every loop)
/// and one linear solve gives the translations.
#pragma once

#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "atnet/expected.hpp"
#include "atnet/graph/network/network.hpp"

namespace atnet::graph {

enum class Algorithm { kGaussNewton, kLevenbergMarquardt };
enum class Initialisation {
  kAuto,          ///< the chordal start, or the file's where that has the lower χ² (initial_values)
  kFile,          ///< the file's initial estimates (frames without one: from the tree)
  kSpanningTree,  ///< compound the most certain ATs outward from the reference
  kChordal,       ///< chordal relaxation: rotations first (linear, projected), then translations
  /// The certified optimum of the isotropic problem (certify.hpp's certified_optimum: from the
  /// chordal start, through the staircase where its certificate fails), then the full problem.
  kCertified,
};
enum class RobustLoss { kNone, kHuber, kCauchy };
/// How a solve ended. A numerical failure (singular normal equations, a step or χ² that is not
/// finite) is not a stop reason: estimate() returns an Error naming the frame or AT.
enum class StopReason { kConverged, kIterationLimit, kLinear };

struct IterationReport {
  int iteration = 0;
  double chi2 = 0.0;
  double lambda = 0.0;  ///< LM damping after this attempt's update (0 for Gauss-Newton)
  double step_norm = 0.0;
  bool accepted = true;
  /// LM: the attempt's gain ratio ρ, the decrease of χ² over the decrease the damped quadratic
  /// model predicts (−gᵀδ + λ δᵀDδ, in χ² units). Accepted when ρ > 0; then λ is multiplied by
  /// max(1/3, 1 − (2ρ − 1)³), else by ν (2, doubling at each rejection in a row). NaN for
  /// Gauss-Newton and where the model predicts no decrease.
  double gain_ratio = std::numeric_limits<double>::quiet_NaN();
};

struct EstimateOptions {
  Algorithm algorithm = Algorithm::kGaussNewton;
  Initialisation initialisation = Initialisation::kAuto;
  /// The gauge: these frames keep their initial pose. Empty: the file's fixed frames, or else the
  /// first frame.
  std::vector<FrameId> reference;
  int max_iterations = 100;
  /// Converged when the relative decrease of χ² is below this ...
  double relative_chi2_tolerance = 1e-7;
  /// ... or the largest step component is below this.
  double step_tolerance = 1e-10;
  /// LM: the damping λ of the first attempt (D = the diagonal of the normal equations).
  double initial_damping = 1e-4;
  RobustLoss loss = RobustLoss::kNone;
  double loss_scale = 1.0;  ///< in units of the whitened error (Huber's δ, Cauchy's c)
  /// Threads for factoring the normal equations; 0: as many as the machine has. The answer is
  /// bitwise the same for every count (FixedBlockCholesky::set_threads).
  int threads = 0;
  /// Called after every iteration (progress display); may be empty.
  std::function<void(const IterationReport&)> on_iteration;
};

template <class Pose>
struct Estimate {
  std::vector<Pose> poses;         ///< per frame, in the reference's (the file's global) frame
  std::vector<FrameId> reference;  ///< the gauge actually used
  Initialisation initialisation = Initialisation::kFile;  ///< the start actually used (never kAuto)
  double chi2_initial = 0.0;
  double chi2_final = 0.0;
  int iterations = 0;
  StopReason reason = StopReason::kConverged;
  std::string message;
  std::vector<IterationReport> history;
  bool converged() const {
    return reason == StopReason::kConverged || reason == StopReason::kLinear;
  }
};

/// Solves the network. Errors (with the frames or ATs named): frames not connected to the
/// reference, an AT with a singular covariance outside the no-angular-error case, conflicting
/// exact rotations, an empty network.
template <class Pose>
Expected<Estimate<Pose>> estimate(const Network<Pose>& network,
                                  const EstimateOptions& options = {});

/// The initial values alone (for tests and for tools that want to show them). kAuto takes the
/// chordal relaxation's start, unless the file gives frames poses and those have the lower χ²
/// (an already optimised log): on the 40 logs in ../shared/data the chordal start was never
/// worse and reaches the best known optimum where the file's start does not (MIT, torus3D,
/// M3500a–c). `used`, if given, says which start was taken (never kAuto).
template <class Pose>
Expected<std::vector<Pose>> initial_values(const Network<Pose>& network,
                                           const std::vector<FrameId>& reference,
                                           Initialisation how, Initialisation* used = nullptr);

/// χ² of the network at the given poses (g2o's definition; robust loss not applied).
template <class Pose>
double chi2(const Network<Pose>& network, const std::vector<Pose>& poses);

/// The gauge the estimator uses when the caller names none.
template <class Pose>
std::vector<FrameId> default_reference(const Network<Pose>& network);

}  // namespace atnet::graph
