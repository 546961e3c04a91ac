// The full-dimensional first-order check against samples whose truth is known: drawn exactly
// from the first-order Gaussian (must pass), a 0.5°-per-step chain (must pass), a 5°-per-step
// chain (must fail, on the shape), and a sample whose position marginal is right but whose x–θ
// correlation is not (must fail on that correlation, which a position-only test cannot see).
#include "atnet/first_order_test.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "atnet/gaussian.hpp"
#include "atnet/monte_carlo.hpp"

namespace atnet {
namespace {

std::vector<Pose2> chain_samples(int steps, double sigma_theta, int n, AT2* first_order) {
  const std::vector<AT2> chain(
      steps, AT2{Pose2(1, 0, 0), Eigen::Vector3d(0.0025, 0.0025, sigma_theta * sigma_theta).asDiagonal()});
  *first_order = compound_chain<Pose2>(chain);
  std::vector<AtSampler<Pose2>> samplers(chain.begin(), chain.end());
  Rng rng(11);
  std::vector<Pose2> s(n);
  for (auto& p : s) {
    p = Pose2();
    for (const auto& smp : samplers) p = compose(p, smp.draw(rng));
  }
  return s;
}

TEST(FirstOrderTest, PassesSamplesOfItsOwnGaussian) {
  AT3 a{Pose3(Eigen::Vector3d(1, 2, 3), Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 1, 0).normalized()))),
        Pose3::Covariance::Identity() * 0.01};
  a.cov(0, 4) = a.cov(4, 0) = 0.004;
  AtSampler<Pose3> sampler(a);
  Rng rng(3);
  std::vector<Pose3> s(20000);
  for (auto& p : s) p = sampler.draw(rng);
  const auto t = test_first_order<Pose3>(a, s);
  EXPECT_TRUE(t.passed()) << t.failures.front();
  EXPECT_NEAR(t.mean_nees, 6.0, 0.15);
  EXPECT_NEAR(t.coverage[2], 0.95, 0.01);
}

TEST(FirstOrderTest, PassesAHalfDegreeChainAndFailsAFiveDegreeOne) {
  AT2 fo;
  const auto fine = chain_samples(10, 0.5 * M_PI / 180, 20000, &fo);
  const auto good = test_first_order<Pose2>(fo, fine);
  EXPECT_TRUE(good.passed()) << good.failures.front();
  const auto coarse = chain_samples(20, 5.0 * M_PI / 180, 20000, &fo);
  const auto bad = test_first_order<Pose2>(fo, coarse);
  ASSERT_FALSE(bad.passed());
  EXPECT_LT(bad.coverage[2], 0.9);  // the 95% region holds far less
  EXPECT_GT(bad.mean_nees, 3.5);
  bool shape = false;
  for (const auto& f : bad.failures) shape = shape || f.find("region") != std::string::npos;
  EXPECT_TRUE(shape);
}

TEST(FirstOrderTest, SeesAWrongXThetaCorrelationThePositionMarginalHides) {
  const Eigen::Matrix3d C = Eigen::Vector3d(0.04, 0.04, 0.01).asDiagonal();
  AT2 claimed{Pose2(1, 0, 0), C};
  AT2 truth = claimed;
  truth.cov(0, 2) = truth.cov(2, 0) = 0.6 * std::sqrt(0.04 * 0.01);
  AtSampler<Pose2> sampler(truth);
  Rng rng(5);
  std::vector<Pose2> s(20000);
  for (auto& p : s) p = sampler.draw(rng);
  const auto t = test_first_order<Pose2>(claimed, s);
  ASSERT_FALSE(t.passed());
  bool corr = false;
  for (const auto& f : t.failures) corr = corr || f.find("x–θ correlation") != std::string::npos;
  EXPECT_TRUE(corr) << t.failures.front();
  // The position marginal alone is right: its variances pass.
  EXPECT_NEAR(t.variance_ratio(0), 1.0, 0.05);
  EXPECT_NEAR(t.variance_ratio(1), 1.0, 0.05);
}

}  // namespace
}  // namespace atnet
