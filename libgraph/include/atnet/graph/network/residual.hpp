/// @file
/// @brief The measurement error of one AT in the global-frame estimator, in g2o's definition so
/// that χ² figures compare with g2o's: e = Log(Z⁻¹·(Xi⁻¹·Xj)) where Log is (x, y, θ) in 2-D and
/// [t; q_vec] (quaternion with w ≥ 0) in 3-D.
///
/// Jacobians are with respect to the parent-side perturbation of the global poses Xi and Xj
/// (pose2.hpp, pose3.hpp): X' = X ⊞ δ, δ expressed in the global (reference) frame.
#pragma once

#include "atnet/pose2.hpp"
#include "atnet/pose3.hpp"

namespace atnet::graph {

Pose2::Tangent measurement_error(const Pose2& z, const Pose2& xi, const Pose2& xj,
                                 Pose2::Jacobian* J_i = nullptr, Pose2::Jacobian* J_j = nullptr);

Pose3::Tangent measurement_error(const Pose3& z, const Pose3& xi, const Pose3& xj,
                                 Pose3::Jacobian* J_i = nullptr, Pose3::Jacobian* J_j = nullptr);

}  // namespace atnet::graph
