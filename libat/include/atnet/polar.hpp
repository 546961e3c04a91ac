/// @file
/// @brief Polar and spherical sensor readings mapped to Cartesian ATs (Appendix B).
#pragma once

#include <Eigen/Core>

#include "atnet/approx_transform.hpp"

namespace atnet {

/// A planar reading: range r, bearing φ and the sensed relative heading θ, with a 3×3 covariance
/// in the order (r, φ, θ).
struct PolarReading {
  double range = 0.0;
  double bearing = 0.0;
  double heading = 0.0;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
};

/// (r, φ, θ) → (r cos φ, r sin φ, θ), C' = J C Jᵀ with J = [[cos φ, −r sin φ, 0],
/// [sin φ, r cos φ, 0], [0, 0, 1]].
AT2 polar_to_cartesian(const PolarReading& reading, Eigen::Matrix3d* J = nullptr);

/// A spatial reading: range, azimuth (about z from x) and elevation (from the x-y plane).
struct SphericalReading {
  double range = 0.0;
  double azimuth = 0.0;
  double elevation = 0.0;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();  ///< order (r, azimuth, elevation)
};

/// A position with its covariance (a point, not a frame).
struct UncertainPoint3 {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
};

/// (r, az, el) → r (cos el cos az, cos el sin az, sin el), C' = J C Jᵀ.
UncertainPoint3 spherical_to_cartesian(const SphericalReading& reading,
                                       Eigen::Matrix3d* J = nullptr);

/// The inverse of the Appendix B mappings for a position: a 2-D point (x, y) → (range, bearing),
/// a 3-D point (x, y, z) → (range, azimuth, elevation), the measurement model of a range-bearing
/// sensing. H (optional): its Jacobian ∂(r, φ[, el])/∂(x, y[, z]):
/// 2-D [[x/r, y/r], [−y/r², x/r²]]; 3-D rows (x, y, z)/r, (−y, x, 0)/ρ², (−xz, −yz, ρ²)/(r²ρ) with
/// ρ = √(x² + y²). The point must not be at the origin (nor, in 3-D, on the z axis).
Eigen::VectorXd polar_of(const Eigen::VectorXd& position, Eigen::MatrixXd* H = nullptr);

}  // namespace atnet
