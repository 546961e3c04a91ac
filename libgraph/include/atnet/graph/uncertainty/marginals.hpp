/// @file
/// @brief Covariances of the global estimate and the AT between any two frames.
///
/// The information matrix H at the estimate is factored once (FixedBlockCholesky, the batch
/// estimator's factor: P H Pᵀ = L Lᵀ in blocks of one frame) and never inverted densely:
/// - Takahashi's recursion on L's block pattern gives every frame's covariance and the
///   cross-covariance of every pair of frames on the pattern (computed once, on first use, in
///   about the time of a few factorisations);
/// - any other pair is answered from forward solves along elimination-tree paths:
///   Σ_uv = Σ_j Ŵ_u[j]ᵀ Ŵ_v[j] with Ŵ = L⁻¹ P E, nonzero only on the path of its block.
/// Only L is kept (one copy, in blocks), so the memory is that of one batch factorisation.
/// `relative(a, b)` is the AT of frame b relative to frame a: mean Xa⁻¹ Xb, covariance
/// J [[Σaa, Σab], [Σba, Σbb]] Jᵀ with J the Jacobian of `between` — the paper's parent-frame
/// convention, cross-covariance included, and independent of the reference (gauge) frame.
/// Its const members may be called from several threads at once (each call keeps its solves in
/// a cache of its own; the recursion runs once, under a lock).
#pragma once

#include <memory>
#include <unordered_map>
#include <utility>
#include <vector>

#include "atnet/approx_transform.hpp"
#include "atnet/expected.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/network/network.hpp"

namespace atnet::graph {

template <class Pose>
class Marginals {
 public:
  using Covariance = typename Pose::Covariance;
  using Cross = typename Pose::Jacobian;

  /// Linearises at the estimate's poses (no damping, robust weights as in `options`) and factors.
  static Expected<Marginals> compute(const Network<Pose>& network, const Estimate<Pose>& estimate,
                                     const EstimateOptions& options = {});

  /// The covariance of frame f's global pose (zero for a reference frame). A frame id out of
  /// range is a programming error: std::out_of_range (Solution::covariance returns an Error).
  Covariance covariance(FrameId f) const;
  /// E[δa δbᵀ] of two frames' global poses (ids checked as covariance's).
  Cross cross_covariance(FrameId a, FrameId b) const;
  /// The AT of frame b relative to frame a. An Error for frames in different components or out
  /// of range.
  Expected<ApproxTransform<Pose>> relative(FrameId a, FrameId b) const;
  /// Many pairs at once: each frame's solves are done once and shared.
  std::vector<Expected<ApproxTransform<Pose>>> relative(
      const std::vector<std::pair<FrameId, FrameId>>& pairs) const;

  /// Runs the Takahashi recursion (if not yet) and returns every frame's covariance.
  const std::vector<Covariance>& all_covariances() const;
  /// True once the recursion has run.
  bool has_inverse_subset() const;

  /// Where the time went (seconds), for benchmarks.
  struct Timings {
    double linearise = 0.0;
    double factorize = 0.0;       ///< one numeric factorisation
    double inverse_subset = 0.0;  ///< the Takahashi recursion (0 until it has run)
    double factor_nonzeros = 0.0;
  };
  Timings timings() const;

  Marginals(Marginals&&) noexcept;
  Marginals& operator=(Marginals&&) noexcept;
  ~Marginals();

 private:
  struct Impl;
  explicit Marginals(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// One frame's global pose and marginal covariance.
template <class Pose>
struct FrameMarginal {
  std::string frame;
  Pose pose;
  typename Pose::Covariance covariance;  ///< zero for a reference frame
};

/// Every frame's pose and marginal covariance from a solved network, in one call (the
/// factorisation and the Takahashi recursion on its pattern; no dense inverse).
template <class Pose>
Expected<std::vector<FrameMarginal<Pose>>> frame_marginals(const Network<Pose>& network,
                                                           const Estimate<Pose>& estimate,
                                                           const EstimateOptions& options = {});

/// The same from marginals already computed for that estimate.
template <class Pose>
Expected<std::vector<FrameMarginal<Pose>>> frame_marginals(const Network<Pose>& network,
                                                           const Estimate<Pose>& estimate,
                                                           const Marginals<Pose>& marginals);

}  // namespace atnet::graph
