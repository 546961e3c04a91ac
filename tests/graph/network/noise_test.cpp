#include "atnet/graph/network/noise.hpp"

#include <gtest/gtest.h>

#include "atnet/rpy.hpp"
#include "atnet/so3.hpp"
#include "support/derivative_checker.hpp"
#include "support/poses.hpp"

namespace atnet::graph {
namespace {

// g2o's errors written out from its definition: e = Z⁻¹·Z' as (x, y, θ), or as [t; q_vec] with the
// quaternion's w made non-negative.
Eigen::Vector3d g2o_error(const Pose2& z, const Pose2& zp) {
  return compose(inverse(z), zp).vector();
}

Pose3::Tangent g2o_error(const Pose3& z, const Pose3& zp) {
  const Pose3 d = compose(inverse(z), zp);
  Eigen::Quaterniond q = d.q;
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  Pose3::Tangent e;
  e << d.t, q.vec();
  return e;
}

// The information over the parent-frame perturbation δ is Jᵀ I J with J = ∂e/∂δ (numerical);
// the converted covariance must be its inverse.
template <class Pose>
void check_against_definition(const Pose& z, const typename Pose::Covariance& I) {
  const Eigen::MatrixXd J = test::numerical_jacobian(
      [&](const Pose& zp) {
        using V = Eigen::Matrix<double, Pose::kDof, 1>;
        return V(g2o_error(z, zp));
      },
      z);
  const Eigen::MatrixXd expected = (J.transpose() * I * J).inverse();
  const auto C = covariance_from_information(z, I, NoiseModel::kG2oLocal);
  ASSERT_TRUE(C.ok());
  EXPECT_LT((C.value() - expected).norm(), 1e-7 * expected.norm()) << C.value() << "\n" << expected;
  // And back.
  const auto I2 = information_from_covariance(z, C.value(), NoiseModel::kG2oLocal);
  EXPECT_LT((I2.value() - I).norm(), 1e-9 * I.norm());
}

TEST(Noise, G2oConventionMatchesItsErrorDefinition) {
  Rng rng(2);
  for (int i = 0; i < 10; ++i) {
    const Eigen::Matrix3d C3 = test::random_covariance<3>(rng);
    check_against_definition(test::random_pose2(rng), Eigen::Matrix3d(C3.inverse()));
    const Pose3::Covariance C6 = test::random_covariance<6>(rng);
    check_against_definition(test::random_pose3(rng), Pose3::Covariance(C6.inverse()));
  }
}

TEST(Noise, ToroRpyIsParameterNoise) {
  // The covariance over (t, rpy) mapped by the rpy Jacobian.
  const Pose3 z(Eigen::Vector3d(1, 2, 3), quaternion_from_rpy(0.2, -0.3, 2.0));
  Rng rng(4);
  const Pose3::Covariance Cp = test::random_covariance<6>(rng);
  const auto C =
      covariance_from_information(z, Pose3::Covariance(Cp.inverse()), NoiseModel::kToroRpy);
  const Eigen::MatrixXd J = test::numerical_jacobian(
      [&](const Pose3::Tangent& p) {
        return Pose3(p.head<3>(), quaternion_from_rpy(p(3), p(4), p(5)));
      },
      Pose3::Tangent((Pose3::Tangent() << z.t, rpy_from_quaternion(z.q)).finished()));
  EXPECT_LT((C.value() - J * Cp * J.transpose()).norm(), 1e-7 * Cp.norm());
}

TEST(Noise, NotPositiveDefiniteNamesTheEigenvalue) {
  Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  I(2, 2) = -0.5;
  const auto C = covariance_from_information(Pose2(), I, NoiseModel::kG2oLocal);
  ASSERT_FALSE(C.ok());
  EXPECT_NE(C.error().message.find("-0.5"), std::string::npos) << C.error().message;
  EXPECT_FALSE(
      information_from_covariance(Pose2(), Eigen::Matrix3d::Zero(), NoiseModel::kG2oLocal).ok());
}

}  // namespace
}  // namespace atnet::graph
