// Internal to libgraph: the AT between two frames from their global poses and the joint covariance
// of the poses' perturbations (the marginals' and the recursive estimator's answers).
#pragma once

#include "atnet/approx_transform.hpp"
#include "atnet/covariance.hpp"

namespace atnet::graph::detail {

// The AT of frame b relative to frame a from their global poses and the joint covariance of the
// poses' perturbations (blocks Σ_aa, Σ_ab, Σ_bb): J Σ Jᵀ with J = [J_a J_b] of between().
template <class Pose, class Block>
ApproxTransform<Pose> relative_from_joint(const Pose& xa, const Pose& xb, const Block& Saa,
                                          const Block& Sab, const Block& Sbb) {
  using Cov = typename Pose::Covariance;
  typename Pose::Jacobian Ja, Jb;
  const Pose mean = between(xa, xb, &Ja, &Jb);
  const Cov JaSabJb = Ja * Cov(Sab) * Jb.transpose();
  return {mean, symmetrized(Cov(Ja * Cov(Saa) * Ja.transpose() + Jb * Cov(Sbb) * Jb.transpose() +
                                JaSabJb + JaSabJb.transpose()))};
}

}  // namespace atnet::graph::detail
