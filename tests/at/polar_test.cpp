#include "atnet/polar.hpp"

#include <gtest/gtest.h>

#include "atnet/monte_carlo.hpp"
#include "support/derivative_checker.hpp"

namespace atnet {
namespace {

TEST(Polar, MeanAndJacobian) {
  PolarReading z{2.0, 0.6, 0.2, Eigen::Vector3d(0.01, 0.003, 0.002).asDiagonal()};
  Eigen::Matrix3d J;
  const AT2 a = polar_to_cartesian(z, &J);
  EXPECT_NEAR(a.mean.x, 2.0 * std::cos(0.6), 1e-15);
  EXPECT_NEAR(a.mean.y, 2.0 * std::sin(0.6), 1e-15);
  EXPECT_NEAR(a.mean.theta(), 0.2, 1e-15);
  const auto f = [](const Eigen::Vector3d& v) {
    PolarReading r{v(0), v(1), v(2), Eigen::Matrix3d::Zero()};
    return Eigen::Vector3d(polar_to_cartesian(r).mean.vector());
  };
  EXPECT_TRUE(test::jacobian_matches(f, Eigen::Vector3d(2.0, 0.6, 0.2), J));
  // The paper's x/r, −y form of Appendix B.
  EXPECT_NEAR(J(0, 0), a.mean.x / 2.0, 1e-15);
  EXPECT_NEAR(J(0, 1), -a.mean.y, 1e-15);
  EXPECT_LT((a.cov - J * z.cov * J.transpose()).norm(), 1e-15);
}

TEST(Polar, CovarianceAgreesWithMonteCarloForSmallBearingError) {
  PolarReading z{5.0, 0.3, 0.0, Eigen::Vector3d(0.01, 1e-4, 1e-4).asDiagonal()};
  const AT2 a = polar_to_cartesian(z);
  Rng rng(4);
  std::vector<Pose2> s;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const double r = z.range + 0.1 * rng.normal(), b = z.bearing + 0.01 * rng.normal();
    s.emplace_back(r * std::cos(b), r * std::sin(b), 0.01 * rng.normal());
  }
  const auto check = compare_with_samples(a, std::span<const Pose2>(s));
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      EXPECT_LT(std::abs(check.cov_error(i, j)), 0.01 + 4 * check.cov_error_sigma(i, j));
}

TEST(Spherical, MeanAndJacobian) {
  SphericalReading z{3.0, 0.4, -0.3, Eigen::Vector3d(0.01, 0.001, 0.002).asDiagonal()};
  Eigen::Matrix3d J;
  const UncertainPoint3 p = spherical_to_cartesian(z, &J);
  EXPECT_NEAR(p.mean.norm(), 3.0, 1e-14);
  EXPECT_NEAR(std::asin(p.mean.z() / 3.0), -0.3, 1e-14);
  EXPECT_NEAR(std::atan2(p.mean.y(), p.mean.x()), 0.4, 1e-14);
  const auto f = [](const Eigen::Vector3d& v) {
    return spherical_to_cartesian({v(0), v(1), v(2), Eigen::Matrix3d::Zero()}).mean;
  };
  EXPECT_TRUE(test::jacobian_matches(f, Eigen::Vector3d(3.0, 0.4, -0.3), J));
}

// polar_of inverts the Appendix B mappings (round trip through polar_to_cartesian and
// spherical_to_cartesian) and its Jacobian is the numerical one.
TEST(PolarOf, InvertsAppendixBWithItsJacobian) {
  const PolarReading z{2.5, -2.2, 0.0, Eigen::Matrix3d::Zero()};
  const AT2 p = polar_to_cartesian(z);
  Eigen::MatrixXd H;
  const Eigen::VectorXd h = polar_of(Eigen::Vector2d(p.mean.x, p.mean.y), &H);
  EXPECT_NEAR(h(0), 2.5, 1e-14);
  EXPECT_NEAR(h(1), -2.2, 1e-14);
  const auto f2 = [](const Eigen::Vector2d& t) { return Eigen::Vector2d(polar_of(t)); };
  EXPECT_TRUE(test::jacobian_matches(f2, Eigen::Vector2d(p.mean.x, p.mean.y), H));
  const SphericalReading s{3.0, 2.0, -0.4, Eigen::Matrix3d::Zero()};
  const Eigen::Vector3d c = spherical_to_cartesian(s).mean;
  const Eigen::VectorXd g = polar_of(c, &H);
  EXPECT_NEAR(g(0), 3.0, 1e-14);
  EXPECT_NEAR(g(1), 2.0, 1e-14);
  EXPECT_NEAR(g(2), -0.4, 1e-14);
  const auto f3 = [](const Eigen::Vector3d& t) { return Eigen::Vector3d(polar_of(t)); };
  EXPECT_TRUE(test::jacobian_matches(f3, c, H));
}

}  // namespace
}  // namespace atnet
