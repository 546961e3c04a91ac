// The unscented transform against closed forms (a linear function: exactly first order) and
// against Monte Carlo (a chain with large angular error: closer than first order).
#include "atnet/unscented.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "atnet/monte_carlo.hpp"

namespace atnet {
namespace {

TEST(Unscented, EqualsFirstOrderWhereCompoundingIsLinear) {
  // No angular error: compounding is linear in the translations.
  std::vector<AT2> chain;
  for (int k = 0; k < 6; ++k) {
    Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
    C(0, 0) = 0.01 * (k + 1);
    C(1, 1) = 0.02;
    C(0, 1) = C(1, 0) = 0.005;
    chain.push_back({Pose2(1.0, 0.2 * k, 0.3 * k), C});
  }
  const auto fo = compound_chain<Pose2>(chain);
  const auto ut = unscented_compound_chain<Pose2>(chain);
  EXPECT_LT((ut.mean.vector() - fo.mean.vector()).norm(), 1e-12);
  EXPECT_LT((ut.cov - fo.cov).norm(), 1e-12);
}

// The weights against Gaussian moments in closed form. For x ~ N(m, σ²) (one component of a
// pose whose covariance is diagonal) and the output x², E = m² + σ² and Var = 4m²σ² + 2σ⁴.
// The scaled transform over n input dimensions reproduces E for every α, β, κ, and reproduces
// Var with 2σ⁴ replaced by (α²(n + κ − 1) + β)σ⁴ (the sigma points on the other axes sit at x =
// m, the central point carries the β weight): so it is exact where α²(n + κ − 1) + β = 2 and off
// by a known amount elsewhere. The other outputs (y, unchanged; θ, constant) test the
// cross-covariances, which are zero, and y's variance, which is exact.
TEST(Unscented, WeightsReproduceGaussianMomentsOfASquareInClosedForm) {
  const double m = 0.7, sx = 0.3, sy = 0.2, st = 0.1;
  const AT2 in{Pose2(m, -0.4, 0.2), Eigen::Vector3d(sx * sx, sy * sy, st * st).asDiagonal()};
  const std::function<Pose2(std::span<const Pose2>)> square = [](std::span<const Pose2> p) {
    return Pose2(p[0].x * p[0].x, p[0].y, 0.0);
  };
  const int n = 3;
  struct Case {
    double alpha, beta, kappa;
  };
  for (const Case c : {Case{1.0, 0.0, 0.0}, Case{1.0, 2.0, -2.0}, Case{0.5, 0.25, 5.0},
                       Case{0.5, 0.0, 0.0}, Case{1.0, 2.0, 0.0}, Case{0.3, 1.0, 1.0}}) {
    SCOPED_TRACE(testing::Message() << "alpha " << c.alpha << " beta " << c.beta << " kappa " << c.kappa);
    const UnscentedOptions o{c.alpha, c.beta, c.kappa};
    const AT2 ut = unscented<Pose2>(std::span<const AT2>(&in, 1), square, o);
    const double s4 = sx * sx * sx * sx;
    const double coefficient = c.alpha * c.alpha * (n + c.kappa - 1) + c.beta;
    EXPECT_NEAR(ut.mean.x, m * m + sx * sx, 1e-12);
    EXPECT_NEAR(ut.mean.y, -0.4, 1e-12);
    EXPECT_NEAR(ut.cov(0, 0), 4 * m * m * sx * sx + coefficient * s4, 1e-12);
    EXPECT_NEAR(ut.cov(1, 1), sy * sy, 1e-12);
    EXPECT_NEAR(ut.cov(0, 1), 0.0, 1e-12);
    EXPECT_NEAR(ut.cov(2, 2), 0.0, 1e-12);
    if (std::abs(coefficient - 2.0) < 1e-12) {
      EXPECT_NEAR(ut.cov(0, 0), 4 * m * m * sx * sx + 2 * s4, 1e-12) << "exact for a Gaussian";
    }
  }
}

// Two inputs: their sigma points are spread over n = 6 dimensions (each input's axes in turn),
// so the same closed form holds with n = 6, and a function of both inputs (the sum of their x)
// has the sum of their variances.
TEST(Unscented, TwoInputsSpreadOverTheStackedDimension) {
  const AT2 a{Pose2(0.5, 0, 0), Eigen::Vector3d(0.04, 0.01, 0.01).asDiagonal()};
  const AT2 b{Pose2(-1.0, 2, 0), Eigen::Vector3d(0.09, 0.01, 0.01).asDiagonal()};
  const std::vector<AT2> in = {a, b};
  const std::function<Pose2(std::span<const Pose2>)> f = [](std::span<const Pose2> p) {
    return Pose2(p[0].x * p[0].x, p[0].x + p[1].x, 0.0);
  };
  const UnscentedOptions o{0.8, 0.5, 1.0};
  const AT2 ut = unscented<Pose2>(in, f, o);
  const double s2 = 0.04, coefficient = 0.64 * (6 + 1.0 - 1) + 0.5;
  EXPECT_NEAR(ut.mean.x, 0.25 + s2, 1e-12);
  EXPECT_NEAR(ut.cov(0, 0), 4 * 0.25 * s2 + coefficient * s2 * s2, 1e-12);
  EXPECT_NEAR(ut.mean.y, -0.5, 1e-12);
  EXPECT_NEAR(ut.cov(1, 1), 0.04 + 0.09, 1e-12);
  EXPECT_NEAR(ut.cov(0, 1), 2 * 0.5 * s2, 1e-12);  // Cov(x², x) = 2mσ²
}

template <class Pose>
void closer_to_monte_carlo(const std::vector<ApproxTransform<Pose>>& chain) {
  const auto fo = compound_chain<Pose>(chain);
  const auto ut = unscented_compound_chain<Pose>(chain);
  const auto mc = monte_carlo_compound_chain<Pose>(chain, 200000, 9);
  const auto& c = mc.sampled.at.cov;
  const double fo_error = (fo.cov - c).norm() / c.norm();
  const double ut_error = (ut.cov - c).norm() / c.norm();
  EXPECT_LT(ut_error, 0.7 * fo_error) << "first order " << fo_error << ", unscented " << ut_error;
  const double fo_mean = minus(fo.mean, mc.sampled.at.mean).norm();
  const double ut_mean = minus(ut.mean, mc.sampled.at.mean).norm();
  EXPECT_LT(ut_mean, 0.1 * fo_mean) << fo_mean << " " << ut_mean;
}

TEST(Unscented, CloserToMonteCarloThanFirstOrderOnAFiveDegreeChain) {
  const double s = 5.0 * M_PI / 180;
  closer_to_monte_carlo(std::vector<AT2>(
      15, AT2{Pose2(1, 0, 0.1), Eigen::Vector3d(0.0025, 0.0025, s * s).asDiagonal()}));
  Pose3::Covariance C = Pose3::Covariance::Zero();
  C.diagonal() << 0.0025, 0.0025, 0.0025, s * s, s * s, s * s;
  closer_to_monte_carlo(std::vector<AT3>(10, AT3{pose3_from_planar(1, 0, 0.1), C}));
}

}  // namespace
}  // namespace atnet
