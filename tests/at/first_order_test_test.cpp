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

// Samples of a Gaussian that differs from the claimed AT in a known way, and the statistics
// against their closed forms. With δ ~ N(μ, kC) under a claimed C: the mean offset in σ is μᵢ/√Cᵢᵢ,
// N m̂ᵀC⁻¹m̂ is about N μᵀC⁻¹μ (plus d, its χ² part), the variance ratio is k, and the share inside
// the claimed P-region is F_χ²(d)(q_P / k) — the Kolmogorov-Smirnov distance is
// sup_x |F(x / k) − F(x)|. Each component of each dimension is tried, offset by 0.3σ (a failure
// of the mean, which must name that component) and scaled by 1.3 (a failure of the variance).
template <class Pose>
void offsets_and_scales_against_closed_forms(const ApproxTransform<Pose>& claimed) {
  constexpr int d = Pose::kDof;
  using Vec = typename Pose::Tangent;
  const int N = 40000;
  const double tol_sigma = 4.0 / std::sqrt(N);  // the mean's standard error is 1/√N σ
  for (int i = 0; i < d; ++i) {
    SCOPED_TRACE(testing::Message() << "dimension " << d << ", component " << i);
    // 0.3σ off in component i.
    Vec mu = Vec::Zero();
    mu(i) = 0.3 * std::sqrt(claimed.cov(i, i));
    ApproxTransform<Pose> shifted{plus(claimed.mean, mu), claimed.cov};
    AtSampler<Pose> sampler(shifted);
    Rng rng(100 + i);
    std::vector<Pose> s(N);
    for (auto& p : s) p = sampler.draw(rng);
    const auto t = test_first_order<Pose>(claimed, s);
    EXPECT_NEAR(t.mean_offset_sigmas(i), 0.3, 0.05 + tol_sigma);
    for (int j = 0; j < d; ++j) {
      if (j != i) EXPECT_LT(std::abs(t.mean_offset_sigmas(j)), 0.3) << j;
      // The spread is about the sample's own mean: an offset leaves the variances alone.
      EXPECT_NEAR(t.variance_ratio(j), 1.0, 0.04) << j;
    }
    const double expected_chi2 = N * mu.dot(claimed.cov.ldlt().solve(mu)) + d;
    EXPECT_NEAR(t.mean_chi2, expected_chi2, 0.2 * expected_chi2);
    ASSERT_FALSE(t.passed());
    const std::string name = (d == 3 ? std::vector<std::string>{"x", "y", "θ"}
                                     : std::vector<std::string>{"x", "y", "z", "φx", "φy", "φz"})[i];
    bool named = false;
    for (const auto& f : t.failures) named = named || f.rfind("the mean is off: " + name + " by 0.", 0) == 0;
    EXPECT_TRUE(named) << t.failures.front();
    // Component i's variance 1.3 times the claimed (its correlations scaled to match).
    const double k = 1.3;
    ApproxTransform<Pose> wide = claimed;
    wide.cov.row(i) *= std::sqrt(k);
    wide.cov.col(i) *= std::sqrt(k);
    AtSampler<Pose> wider(wide);
    for (auto& p : s) p = wider.draw(rng);
    const auto v = test_first_order<Pose>(claimed, s);
    EXPECT_NEAR(v.variance_ratio(i), k, 0.04);
    for (int j = 0; j < d; ++j) {
      if (j != i) EXPECT_NEAR(v.variance_ratio(j), 1.0, 0.04) << j;
    }
    ASSERT_FALSE(v.passed());
    int variances = 0;
    bool this_one = false;
    for (const auto& f : v.failures) {
      variances += f.find("'s variance is") != std::string::npos;
      const std::string lead = name + "'s variance is ";
      this_one = this_one || (f.rfind(lead, 0) == 0 && std::abs(std::stod(f.substr(lead.size())) - k) < 0.04);
    }
    EXPECT_TRUE(this_one) << v.failures.front();
    EXPECT_EQ(variances, 1);
  }
  // Every component scaled by k: the coverage of each region and the KS distance in closed form.
  for (double k : {0.7, 1.5}) {
    SCOPED_TRACE(testing::Message() << "dimension " << d << ", scale " << k);
    AtSampler<Pose> sampler(ApproxTransform<Pose>{claimed.mean, k * claimed.cov});
    Rng rng(7);
    std::vector<Pose> s(N);
    for (auto& p : s) p = sampler.draw(rng);
    const auto t = test_first_order<Pose>(claimed, s);
    ASSERT_EQ(t.coverage.size(), t.probabilities.size());
    for (std::size_t q = 0; q < t.probabilities.size(); ++q) {
      const double expected = chi2_cdf(chi2_quantile(t.probabilities[q], d) / k, d);
      EXPECT_NEAR(t.coverage[q], expected, 4 * std::sqrt(expected * (1 - expected) / N) + 1e-3) << q;
    }
    double ks = 0.0;
    for (double x = 1e-3; x < 60; x += 1e-3) ks = std::max(ks, std::abs(chi2_cdf(x / k, d) - chi2_cdf(x, d)));
    EXPECT_NEAR(t.ks_distance, ks, 2.0 / std::sqrt(N));
    EXPECT_NEAR(t.mean_nees, k * d, 0.05 * k * d);
    EXPECT_FALSE(t.passed());
  }
}

TEST(FirstOrderTest, OffsetsAndScalesMatchTheirClosedFormsInEveryComponent) {
  Eigen::Matrix3d C;
  C << 0.04, 0.01, 0.002, 0.01, 0.09, -0.003, 0.002, -0.003, 0.01;
  offsets_and_scales_against_closed_forms<Pose2>(AT2{Pose2(1, 2, 0.3), C});
  Pose3::Covariance C3 = Pose3::Covariance::Identity() * 0.01;
  C3(0, 4) = C3(4, 0) = 0.004;
  C3(1, 2) = C3(2, 1) = -0.003;
  C3(3, 5) = C3(5, 3) = 0.002;
  C3(2, 2) = 0.04;
  offsets_and_scales_against_closed_forms<Pose3>(AT3{
      Pose3(Eigen::Vector3d(1, -2, 0.5), Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d(0, 1, 1).normalized()))),
      C3});
}

}  // namespace
}  // namespace atnet
