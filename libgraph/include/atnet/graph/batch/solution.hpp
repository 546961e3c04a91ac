/// @file
/// @brief A solved network, asked by frame name: the one object a program needs after a solve.
///
/// `Solution::solve(network, options)` runs the global-frame estimator (estimate.hpp) and keeps
/// the network, the estimate and the options together, so the marginals are linearised with the
/// same robust loss and gauge as the solve without the caller passing them again. Frames are
/// named as in the file ("17" for a g2o vertex 17); every query checks its names and ids and
/// returns an Error for an unknown one. The marginals (one factorisation) are computed on the
/// first query that needs them and shared by all later ones; a Solution may be queried from
/// several threads (its queries are serialised: the marginals' scratch space is shared).
///
///     auto net = atnet::io::read_network<atnet::Pose2>("intel.g2o");
///     auto sol = atnet::graph::Solution<atnet::Pose2>::solve(std::move(net->network));
///     auto at = sol->relative("0", "1727");   // Expected<ApproxTransform<Pose2>>
#pragma once

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "atnet/approx_transform.hpp"
#include "atnet/expected.hpp"
#include "atnet/graph/batch/certify.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/graph/network/network.hpp"
#include "atnet/graph/uncertainty/trust.hpp"

namespace atnet::graph {

template <class Pose>
class Solution {
 public:
  using AT = ApproxTransform<Pose>;

  /// Solves with the global estimator. The Error of a failed solve (frames not connected to the
  /// reference, a singular system, a step that is not finite) is returned as it is.
  static Expected<Solution> solve(Network<Pose> network, const EstimateOptions& options = {});
  static Expected<Solution> solve(std::shared_ptr<const Network<Pose>> network,
                                  const EstimateOptions& options = {});
  /// Wraps an estimate made elsewhere (the Ceres backend) with the options it was made with.
  /// An Error if the estimate does not have one pose per frame.
  static Expected<Solution> of(std::shared_ptr<const Network<Pose>> network,
                               Estimate<Pose> estimate, const EstimateOptions& options = {});

  const Network<Pose>& network() const { return *network_; }
  const Estimate<Pose>& estimate() const { return estimate_; }
  const EstimateOptions& options() const { return options_; }
  double chi2() const { return estimate_.chi2_final; }
  int iterations() const { return estimate_.iterations; }
  bool converged() const { return estimate_.converged(); }

  /// The frame of this name, or an Error naming it.
  Expected<FrameId> frame(const std::string& name) const;
  /// A frame's pose in the reference (the file's global) frame.
  Expected<Pose> pose(const std::string& frame) const;
  Expected<Pose> pose(FrameId frame) const;
  /// A frame's marginal covariance (zero for a reference frame).
  Expected<typename Pose::Covariance> covariance(const std::string& frame) const;
  Expected<typename Pose::Covariance> covariance(FrameId frame) const;
  /// The AT of `to` relative to `from`, with the covariance of the joint marginal (the paper's
  /// parent-frame convention; independent of the gauge).
  Expected<AT> relative(const std::string& from, const std::string& to) const;
  Expected<AT> relative(FrameId from, FrameId to) const;
  /// Many pairs, sharing the solves: one Expected per pair, in order.
  std::vector<Expected<AT>> relative(
      const std::vector<std::pair<std::string, std::string>>& pairs) const;
  /// Every frame's pose and marginal covariance.
  Expected<std::vector<FrameMarginal<Pose>>> frame_marginals() const;

  /// What should make a user distrust the solution (trust.hpp): χ² against its degrees of
  /// freedom, the iteration limit. Empty when there is nothing to say.
  std::vector<std::string> warnings(const TrustOptions& trust = {}) const;
  /// The same for one answer (its angular uncertainty); `what` names it in the message.
  std::vector<std::string> warnings(const AT& answer, const std::string& what,
                                    const TrustOptions& trust = {}) const;

  /// The certificate of global optimality of this estimate, for the isotropic problem
  /// (certify.hpp), the gauge's first reference frame held.
  Expected<Certificate<Pose>> certify(const CertifyOptions& options = {}) const;

  /// The marginals (factored on first use); an Error if the information matrix is singular.
  /// Queries made on them directly are not serialised: one thread at a time.
  Expected<const Marginals<Pose>*> marginals() const;

 private:
  struct Lazy;
  Solution(std::shared_ptr<const Network<Pose>> network, Estimate<Pose> estimate,
           EstimateOptions options);
  Status check(FrameId f) const;

  std::shared_ptr<const Network<Pose>> network_;
  Estimate<Pose> estimate_;
  EstimateOptions options_;
  std::shared_ptr<Lazy> lazy_;
};

using Solution2 = Solution<Pose2>;
using Solution3 = Solution<Pose3>;

}  // namespace atnet::graph
