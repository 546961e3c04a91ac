/// @file
/// @brief The rotation group SO(3): hat, Exp, Log and their Jacobians.
///
/// Convention (docs/conventions.md): a rotation R is perturbed on the parent (left) side, R' = Exp(δφ)·R.
/// The Jacobians returned here are for that convention:
///   Exp(φ + dφ) = Exp(J_l(φ)·dφ)·Exp(φ)   and   Log(Exp(dφ)·R) = Log(R) + J_l⁻¹(Log R)·dφ,
/// with J_l the left Jacobian of SO(3).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace atnet::so3 {

using Vector3 = Eigen::Vector3d;
using Matrix3 = Eigen::Matrix3d;
using Quaternion = Eigen::Quaterniond;

/// [v]×, the matrix with [v]× w = v × w.
Matrix3 hat(const Vector3& v);

/// Exp: rotation vector φ (axis·angle) to a unit quaternion with w ≥ 0.
/// @param[out] J_phi optional: J_l(φ), the Jacobian of the result w.r.t. φ (left perturbation).
Quaternion exp(const Vector3& phi, Matrix3* J_phi = nullptr);

/// Log: unit quaternion to rotation vector with angle in [0, π]; q and -q give the same result.
/// @param[out] J_q optional: J_l⁻¹(φ), the Jacobian of φ w.r.t. a left perturbation of q.
Vector3 log(const Quaternion& q, Matrix3* J_q = nullptr);

/// The left Jacobian J_l(φ) = I + (1−cos θ)/θ² [φ]× + (θ−sin θ)/θ³ [φ]×², θ = |φ|.
Matrix3 left_jacobian(const Vector3& phi);

/// Its inverse, J_l⁻¹(φ) = I − ½[φ]× + (1/θ² − (1+cos θ)/(2θ sin θ)) [φ]×² (θ < π).
Matrix3 left_jacobian_inverse(const Vector3& phi);

}  // namespace atnet::so3
