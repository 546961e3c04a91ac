/// @file
/// @brief Conversions between files' noise models and the paper's parent-frame covariance.
///
/// g2o's error for a measurement Z of Xi⁻¹·Xj lives in Z's local frame: in 2-D [x y θ] of
/// Z⁻¹·(Xi⁻¹·Xj); in 3-D [t; q_vec] with q_vec ≈ φ/2. A local error e moves Z to Z·Exp(e), which in
/// the parent-frame perturbation of pose2.hpp / pose3.hpp is δ = G e with G = diag(R_Z, 1) (2-D,
/// exact) or G = diag(R_Z, 2 R_Z) (3-D, first order). So C = G I⁻¹ Gᵀ and I = G⁻ᵀ C⁻¹ G⁻¹.
/// TORO's 3-D information is over (x y z roll pitch yaw), treated as parameter noise.
#pragma once

#include "atnet/approx_transform.hpp"
#include "atnet/expected.hpp"
#include "atnet/graph/network/network.hpp"

namespace atnet::graph {

/// The Jacobian G = ∂δ/∂e from a file's local error to the parent-frame perturbation at Z.
template <class Pose>
typename Pose::Jacobian local_error_to_parent(const Pose& z, NoiseModel model);

/// The parent-frame covariance of an information matrix given in a file's convention. An Error
/// (naming the smallest eigenvalue) if the information is not positive definite.
template <class Pose>
Expected<typename Pose::Covariance> covariance_from_information(const Pose& z,
                                                                const typename Pose::Covariance& I,
                                                                NoiseModel model);

/// The information matrix in a file's convention for a parent-frame covariance; an Error if the
/// covariance is singular (a file cannot hold an exactly known component).
template <class Pose>
Expected<typename Pose::Covariance> information_from_covariance(const Pose& z,
                                                                const typename Pose::Covariance& C,
                                                                NoiseModel model);

}  // namespace atnet::graph
