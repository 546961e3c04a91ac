/// @file
/// @brief Spatial pose (translation t, unit quaternion q): the mean of a 6-DoF AT.
///
/// Tangent order [δt; δφ] (translation, then rotation vector); metres and radians.
/// Perturbation (docs/conventions.md): the perturbed pose is (t + δt, Exp(δφ)·R) — translation added in the
/// parent frame, rotation applied on the parent side. This is the paper's convention carried to
/// 6-DoF; it has no poles. All Jacobians below are for that convention, and in the plane they
/// reduce exactly to the 2-D matrices of pose2.hpp.
///
/// The quaternion is kept unit; its sign is not normalised (q and -q are the same rotation), so
/// nothing here depends on w ≥ 0.
#pragma once

#include <cmath>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace atnet {

struct Pose3 {
  static constexpr int kDof = 6;
  using Tangent = Eigen::Matrix<double, 6, 1>;
  using Jacobian = Eigen::Matrix<double, 6, 6>;
  using Covariance = Eigen::Matrix<double, 6, 6>;

  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();

  Pose3() = default;
  /// q is normalised.
  Pose3(const Eigen::Vector3d& t_, const Eigen::Quaterniond& q_) : t(t_), q(q_.normalized()) {}

  static Pose3 identity() { return {}; }
  Eigen::Matrix3d rotation() const { return q.toRotationMatrix(); }
  const Eigen::Vector3d& translation() const { return t; }
  Eigen::Vector3d transform(const Eigen::Vector3d& p) const { return t + q * p; }
};

/// Compounding a ⊕ b: (t_a + R_a t_b, q_a q_b).
/// @param[out] J_a optional: H = [[I, −[t − t_a]×], [0, I]] with t the result's translation.
/// @param[out] J_b optional: K = [[R_a, 0], [0, R_a]].
Pose3 compose(const Pose3& a, const Pose3& b, Pose3::Jacobian* J_a = nullptr,
              Pose3::Jacobian* J_b = nullptr);

/// Reversal a^R = (−Rᵀt, q⁻¹).
/// @param[out] J_a optional: [[−Rᵀ, −Rᵀ[t]×], [0, −Rᵀ]].
Pose3 inverse(const Pose3& a, Pose3::Jacobian* J_a = nullptr);

/// a^R ⊕ b.
Pose3 between(const Pose3& a, const Pose3& b, Pose3::Jacobian* J_a = nullptr,
              Pose3::Jacobian* J_b = nullptr);

/// The perturbation (t + δt, Exp(δφ)·q).
Pose3 plus(const Pose3& a, const Pose3::Tangent& delta);

/// The δ with plus(a, δ) = b (rotation part Log(q_b q_a⁻¹), angle ≤ π).
Pose3::Tangent minus(const Pose3& b, const Pose3& a);

/// SE(3) exponential of the twist ξ = [ρ; φ]: (J_l(φ)ρ, Exp(φ)).
/// @param[out] J_xi optional: ∂Exp(ξ)/∂ξ in this file's perturbation convention.
Pose3 se3_exp(const Pose3::Tangent& xi, Pose3::Jacobian* J_xi = nullptr);

/// SE(3) logarithm, the inverse of se3_exp (rotation angle ≤ π).
/// @param[out] J_pose optional: ∂Log(T)/∂T for a perturbation of T in this file's convention.
Pose3::Tangent se3_log(const Pose3& pose, Pose3::Jacobian* J_pose = nullptr);

/// The pose of the plane: (x, y, 0) and a rotation θ about z.
Pose3 pose3_from_planar(double x, double y, double theta);

/// True if the translation and the quaternion are finite and the quaternion is unit (1e-6).
inline bool is_finite(const Pose3& p) {
  return p.t.allFinite() && p.q.coeffs().allFinite() && std::abs(p.q.norm() - 1.0) < 1e-6;
}

}  // namespace atnet
