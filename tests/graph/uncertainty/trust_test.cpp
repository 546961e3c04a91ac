// The warnings' thresholds against their independent sources: a Monte Carlo of compounded chains
// for the angular limit, the χ² quantile for the χ² check, closed forms for the degrees of
// freedom, and a simulated log whose dead-reckoning start ends in a local minimum.
#include "atnet/graph/uncertainty/trust.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "atnet/gaussian.hpp"
#include "atnet/graph/network/simulate.hpp"
#include "atnet/monte_carlo.hpp"
#include "support/networks.hpp"

namespace atnet::graph {
namespace {

// The share of Monte Carlo samples of an n-step chain's end inside its first-order 95% region.
double coverage_95(int n, double step_sigma_theta, AT2* first_order) {
  const std::vector<AT2> chain(
      n, AT2{Pose2(1, 0, 0), Eigen::Vector3d(0.0025, 0.0025, step_sigma_theta * step_sigma_theta).asDiagonal()});
  *first_order = compound_chain<Pose2>(chain);
  std::vector<AtSampler<Pose2>> samplers(chain.begin(), chain.end());
  Rng rng(2);
  const double k2 = chi2_quantile(0.95, 3);
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(first_order->cov);
  const int N = 20000;
  int inside = 0;
  for (int k = 0; k < N; ++k) {
    Pose2 p;
    for (const auto& s : samplers) p = compose(p, s.draw(rng));
    const Eigen::Vector3d d = minus(p, first_order->mean);
    inside += d.dot(ldlt.solve(d)) <= k2;
  }
  return static_cast<double>(inside) / N;
}

TEST(Trust, AngularLimitAgreesWithAMonteCarloOfChains) {
  const TrustOptions o;
  EXPECT_NEAR(o.max_angle_sigma * 180 / M_PI, 8.0, 1e-12);
  for (int n : {2, 5, 10, 20}) {
    SCOPED_TRACE(n);
    // The end's σθ just below the limit: the first-order region holds, and nothing is said.
    AT2 fo;
    double cover = coverage_95(n, 0.98 * o.max_angle_sigma / std::sqrt(n), &fo);
    ASSERT_LT(std::sqrt(fo.cov(2, 2)), o.max_angle_sigma);
    EXPECT_GT(cover, 0.915);
    EXPECT_TRUE(answer_warnings(fo, "end", o).empty());
    // Twice the limit: flagged; and past two steps the region is clearly wrong.
    cover = coverage_95(n, 2.0 * o.max_angle_sigma / std::sqrt(n), &fo);
    if (n > 2) EXPECT_LT(cover, 0.89);
    const auto w = answer_warnings(fo, "end", o);
    ASSERT_EQ(w.size(), 1u);
    EXPECT_NE(w[0].find("check it by Monte Carlo"), std::string::npos) << w[0];
    EXPECT_EQ(w[0].find("--"), std::string::npos) << "a library message names options, not flags: " << w[0];
  }
  // 3-D: the largest rotation component counts.
  AT3 a3;
  a3.cov = Eigen::Matrix<double, 6, 1>(0.01, 0.01, 0.01, 1e-4, 0.09, 1e-4).asDiagonal();
  EXPECT_EQ(answer_warnings(a3, "x", o).size(), 1u);
  a3.cov(4, 4) = 0.015;  // 7.0°
  EXPECT_TRUE(answer_warnings(a3, "x", o).empty());
}

// In 3-D the measure is the standard deviation of the most uncertain rotation component (φx, φy,
// φz), in radians, whichever axis it is on; translations (in metres, however large) do not
// count, and three rotation components each just below the limit are not added up.
TEST(Trust, ThreeDimensionalAngularMeasureIsTheLargestRotationComponent) {
  const TrustOptions o;
  const double below = std::pow(0.98 * o.max_angle_sigma, 2), above = std::pow(1.02 * o.max_angle_sigma, 2);
  for (int axis = 3; axis < 6; ++axis) {
    SCOPED_TRACE(axis);
    AT3 a;
    a.cov = Eigen::Matrix<double, 6, 1>(100.0, 100.0, 100.0, 1e-6, 1e-6, 1e-6).asDiagonal();
    EXPECT_TRUE(answer_warnings(a, "x", o).empty()) << "metres are not radians";
    a.cov(axis, axis) = above;
    const auto w = answer_warnings(a, "x", o);
    ASSERT_EQ(w.size(), 1u);
    // The message gives that component's σ in degrees.
    EXPECT_NE(w[0].find(std::to_string(static_cast<int>(std::floor(1.02 * 8.0))) + "."), std::string::npos) << w[0];
    a.cov(axis, axis) = below;
    EXPECT_TRUE(answer_warnings(a, "x", o).empty());
  }
  AT3 all;
  all.cov = Eigen::Matrix<double, 6, 1>(0.01, 0.01, 0.01, below, below, below).asDiagonal();
  EXPECT_TRUE(answer_warnings(all, "x", o).empty()) << "each component is within the limit";
  // 2-D: θ, and not x or y.
  AT2 a2;
  a2.cov = Eigen::Vector3d(100.0, 100.0, below).asDiagonal();
  EXPECT_TRUE(answer_warnings(a2, "x", o).empty());
  a2.cov(2, 2) = above;
  EXPECT_EQ(answer_warnings(a2, "x", o).size(), 1u);
}

TEST(Trust, DegreesOfFreedomAreTheMeasurementsLessTheUnknowns) {
  test::SyntheticOptions so;
  so.frames = 100;
  so.loop_closures = 30;
  const auto s2 = test::synthetic_network<Pose2>(so);
  auto e2 = estimate(s2.network);
  ASSERT_TRUE(e2.ok());
  EXPECT_EQ(degrees_of_freedom(s2.network, *e2), 3 * s2.network.at_count() - 3 * 99);
  const auto s3 = test::synthetic_network<Pose3>(so);
  auto e3 = estimate(s3.network);
  ASSERT_TRUE(e3.ok());
  EXPECT_EQ(degrees_of_freedom(s3.network, *e3), 6 * s3.network.at_count() - 6 * 99);
  so.angular_error = false;  // translations only: 2 per AT, 2 per free frame
  const auto lin = test::synthetic_network<Pose2>(so);
  auto el = estimate(lin.network);
  ASSERT_TRUE(el.ok());
  EXPECT_EQ(degrees_of_freedom(lin.network, *el), 2 * lin.network.at_count() - 2 * 99);
}

TEST(Trust, Chi2WarningAtTheQuantileOfItsDegreesOfFreedom) {
  test::SyntheticOptions so;
  so.frames = 50;
  so.loop_closures = 20;
  const auto s = test::synthetic_network<Pose2>(so);
  auto e = estimate(s.network);
  ASSERT_TRUE(e.ok());
  const int dof = degrees_of_freedom(s.network, *e);
  const double q = chi2_quantile(0.999, dof);
  Estimate<Pose2> at = e.value();
  at.chi2_final = q * (1 - 1e-9);
  EXPECT_TRUE(solution_warnings(s.network, at).empty());
  at.chi2_final = q * (1 + 1e-9);
  const auto w = solution_warnings(s.network, at);
  ASSERT_EQ(w.size(), 1u);
  EXPECT_NE(w[0].find("implausible for " + std::to_string(dof) + " degrees of freedom"),
            std::string::npos)
      << w[0];
  at.reason = StopReason::kIterationLimit;
  EXPECT_EQ(solution_warnings(s.network, at).size(), 2u);
  for (const auto& m : solution_warnings(s.network, at))
    EXPECT_EQ(m.find("--"), std::string::npos) << "a library message names options, not flags: " << m;
}

// A log with 14° of heading noise per step: from its dead-reckoned start the estimator converges
// to a local minimum that only the χ² test reveals; from the chordal relaxation it does not.
TEST(Trust, ALocalMinimumFromDeadReckoningIsFlagged) {
  ManhattanOptions mo;
  mo.poses = 1000;
  mo.seed = 1;
  mo.sigma = {0.05, 0.05, 0.25};
  const auto w = manhattan_world(mo);
  ASSERT_TRUE(w.ok());
  EstimateOptions o;
  o.initialisation = Initialisation::kFile;
  auto from_file = estimate(w->network, o);
  ASSERT_TRUE(from_file.ok());
  EXPECT_TRUE(from_file->converged());  // "converged", yet not the optimum
  const auto warned = solution_warnings(w->network, *from_file);
  ASSERT_FALSE(warned.empty());
  EXPECT_NE(warned[0].find("local minimum"), std::string::npos);
  o.initialisation = Initialisation::kChordal;
  auto chordal = estimate(w->network, o);
  ASSERT_TRUE(chordal.ok());
  EXPECT_LT(chordal->chi2_final, 0.5 * from_file->chi2_final);
  EXPECT_TRUE(solution_warnings(w->network, *chordal).empty());
  // The default start finds the chordal answer, not the file's local minimum.
  auto by_default = estimate(w->network);
  ASSERT_TRUE(by_default.ok());
  EXPECT_EQ(by_default->initialisation, Initialisation::kChordal);
  EXPECT_NEAR(by_default->chi2_final, chordal->chi2_final, 1e-9 * chordal->chi2_final);
}

}  // namespace
}  // namespace atnet::graph
