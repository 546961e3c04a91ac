#include "atnet/graph/network/noise.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <sstream>

#include "atnet/covariance.hpp"
#include "atnet/rpy.hpp"

namespace atnet::graph {

template <>
Pose2::Jacobian local_error_to_parent(const Pose2& z, NoiseModel) {
  Pose2::Jacobian G = Pose2::Jacobian::Identity();
  G.topLeftCorner<2, 2>() = z.rotation();
  return G;
}

template <>
Pose3::Jacobian local_error_to_parent(const Pose3& z, NoiseModel model) {
  Pose3::Jacobian G = Pose3::Jacobian::Zero();
  const Eigen::Matrix3d R = z.rotation();
  if (model == NoiseModel::kToroRpy) {
    const Eigen::Vector3d rpy = rpy_from_quaternion(z.q);
    G.topLeftCorner<3, 3>().setIdentity();
    G.bottomRightCorner<3, 3>() = rotation_from_rpy_jacobian(rpy(0), rpy(1), rpy(2));
  } else {
    G.topLeftCorner<3, 3>() = R;
    G.bottomRightCorner<3, 3>() = 2.0 * R;
  }
  return G;
}

template <class Pose>
Expected<typename Pose::Covariance> covariance_from_information(const Pose& z,
                                                                const typename Pose::Covariance& I,
                                                                NoiseModel model) {
  using M = typename Pose::Covariance;
  // The fixed-size Cholesky decides; the general check runs only to word the error.
  Eigen::LLT<M> llt(symmetrized(I));
  if (!I.allFinite() || llt.info() != Eigen::Success || I != I.transpose()) {
    if (Status s = check_positive_definite(I); !s) return Error{s.message()};
    if (llt.info() != Eigen::Success) {
      return Error{"information matrix is not positive definite (Cholesky failed)"};
    }
  }
  const M local = llt.solve(M::Identity());
  const typename Pose::Jacobian G = local_error_to_parent(z, model);
  return symmetrized(M(G * local * G.transpose()));
}

template <class Pose>
Expected<typename Pose::Covariance> information_from_covariance(const Pose& z,
                                                                const typename Pose::Covariance& C,
                                                                NoiseModel model) {
  using M = typename Pose::Covariance;
  const typename Pose::Jacobian G = local_error_to_parent(z, model);
  const M Ginv = G.inverse();
  const M local = Ginv * C * Ginv.transpose();
  Eigen::LLT<M> llt(symmetrized(local));
  const double scale = local.diagonal().cwiseAbs().maxCoeff();
  if (llt.info() != Eigen::Success || !(scale > 0.0) ||
      llt.matrixLLT().diagonal().cwiseAbs2().minCoeff() <= 1e-14 * scale) {
    return Error{
        "covariance is singular: a g2o/TORO file cannot represent an exactly known "
        "component"};
  }
  return symmetrized(M(llt.solve(M::Identity())));
}

template Expected<Pose2::Covariance> covariance_from_information(const Pose2&,
                                                                 const Pose2::Covariance&,
                                                                 NoiseModel);
template Expected<Pose3::Covariance> covariance_from_information(const Pose3&,
                                                                 const Pose3::Covariance&,
                                                                 NoiseModel);
template Expected<Pose2::Covariance> information_from_covariance(const Pose2&,
                                                                 const Pose2::Covariance&,
                                                                 NoiseModel);
template Expected<Pose3::Covariance> information_from_covariance(const Pose3&,
                                                                 const Pose3::Covariance&,
                                                                 NoiseModel);

}  // namespace atnet::graph
