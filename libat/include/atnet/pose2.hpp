/// @file
/// @brief Planar pose (x, y, θ): the mean of a 2-D approximate transformation.
///
/// Tangent order (x, y, θ); units metres (or the file's unit) and radians; θ kept in (-π, π].
/// Perturbation (docs/conventions.md, the paper's parametrisation): the coordinates themselves are
/// perturbed, (x + δx, y + δy, θ + δθ), i.e. translation added in the parent frame and rotation
/// applied on the parent side. All Jacobians below are for that convention; they are the paper's
/// H, K (Eq. 3) and R (Eq. 7) matrices.
#pragma once

#include <Eigen/Core>

#include "atnet/angle.hpp"

namespace atnet {

struct Pose2 {
  static constexpr int kDof = 3;
  using Tangent = Eigen::Vector3d;
  using Jacobian = Eigen::Matrix3d;
  using Covariance = Eigen::Matrix3d;

  double x = 0.0;
  double y = 0.0;

  Pose2() = default;
  /// θ is wrapped into (-π, π].
  Pose2(double x_, double y_, double theta);
  explicit Pose2(const Tangent& v) : Pose2(v(0), v(1), v(2)) {}

  static Pose2 identity() { return {}; }
  /// The heading θ in (-π, π].
  double theta() const { return theta_; }
  /// cos θ and sin θ, kept with θ so that compounding needs no trigonometry (the rotation is a
  /// unit complex number, renormalised after every product).
  double cos_theta() const { return c_; }
  double sin_theta() const { return s_; }
  /// (x, y, θ) as a vector.
  Tangent vector() const { return {x, y, theta_}; }
  Eigen::Vector2d translation() const { return {x, y}; }
  /// The rotation matrix of θ.
  Eigen::Matrix2d rotation() const;
  /// The point p (given in this pose's frame) expressed in the parent frame.
  Eigen::Vector2d transform(const Eigen::Vector2d& p) const;

 private:
  friend Pose2 compose(const Pose2&, const Pose2&, Eigen::Matrix3d*, Eigen::Matrix3d*);
  friend Pose2 inverse(const Pose2&, Eigen::Matrix3d*);
  double theta_ = 0.0;
  double c_ = 1.0;
  double s_ = 0.0;
};

/// Compounding a ⊕ b (Eq. 1): b expressed in a's frame, seen from a's parent.
/// @param[out] J_a optional: H of Eq. (3), ∂(a ⊕ b)/∂a.
/// @param[out] J_b optional: K of Eq. (3), ∂(a ⊕ b)/∂b.
Pose2 compose(const Pose2& a, const Pose2& b, Pose2::Jacobian* J_a = nullptr,
              Pose2::Jacobian* J_b = nullptr);

/// Reversal a^R (Eq. 5): the parent's pose seen from a.
/// @param[out] J_a optional: R of Eq. (7).
Pose2 inverse(const Pose2& a, Pose2::Jacobian* J_a = nullptr);

/// a^R ⊕ b: the pose of b relative to a when both are given in one parent frame.
Pose2 between(const Pose2& a, const Pose2& b, Pose2::Jacobian* J_a = nullptr,
              Pose2::Jacobian* J_b = nullptr);

/// The perturbation: (x + δx, y + δy, wrap(θ + δθ)).
Pose2 plus(const Pose2& a, const Pose2::Tangent& delta);

/// The δ with plus(a, δ) = b; its angle is wrapped, so it is the shortest rotation.
Pose2::Tangent minus(const Pose2& b, const Pose2& a);

/// True if x, y and θ are finite numbers.
inline bool is_finite(const Pose2& p) { return p.vector().allFinite(); }

}  // namespace atnet
