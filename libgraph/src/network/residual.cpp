#include "atnet/graph/network/residual.hpp"

#include "atnet/so3.hpp"

namespace atnet::graph {

Pose2::Tangent measurement_error(const Pose2& z, const Pose2& xi, const Pose2& xj,
                                 Pose2::Jacobian* J_i, Pose2::Jacobian* J_j) {
  // E = Z⁻¹ ⊕ D with D = Xi⁻¹ ⊕ Xj; in 2-D the coordinates are the perturbation, so ∂e/∂D is
  // compounding's K for Z⁻¹: diag(R_Zᵀ, 1).
  Pose2::Jacobian Da, Db, K;
  const Pose2 d = between(xi, xj, J_i ? &Da : nullptr, J_j ? &Db : nullptr);
  const Pose2 e = compose(inverse(z), d, nullptr, &K);
  if (J_i) *J_i = K * Da;
  if (J_j) *J_j = K * Db;
  return e.vector();
}

Pose3::Tangent measurement_error(const Pose3& z, const Pose3& xi, const Pose3& xj,
                                 Pose3::Jacobian* J_i, Pose3::Jacobian* J_j) {
  Pose3::Jacobian Da, Db, K;
  const bool jac = J_i || J_j;
  const Pose3 d = between(xi, xj, J_i ? &Da : nullptr, J_j ? &Db : nullptr);
  const Pose3 e = compose(inverse(z), d, nullptr, jac ? &K : nullptr);
  Eigen::Quaterniond q = e.q;
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  Pose3::Tangent err;
  err << e.t, q.vec();
  if (jac) {
    // ∂q_vec/∂δφ for q' = Exp(δφ)·q: ½(w I − [u]×) with q = (w, u).
    Pose3::Jacobian G = Pose3::Jacobian::Identity();
    G.bottomRightCorner<3, 3>() = 0.5 * (q.w() * Eigen::Matrix3d::Identity() - so3::hat(q.vec()));
    const Pose3::Jacobian GK = G * K;
    if (J_i) *J_i = GK * Da;
    if (J_j) *J_j = GK * Db;
  }
  return err;
}

}  // namespace atnet::graph
