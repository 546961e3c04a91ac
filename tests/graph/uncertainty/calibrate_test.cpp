// Variance-component calibration against a simulator written here: every AT drawn from exactly
// its true Gaussian, then declared with known wrong factors. Checked: the factors are recovered
// within their 95% intervals over many seeds; after calibration the NEES of queries is in its
// 95% band (and before it is not); the redundancies add up to the degrees of freedom (an
// identity of least squares); wrong loop closures are excluded by name; a tree has nothing to
// estimate; bad group specifications are errors.
#include "atnet/graph/uncertainty/calibrate.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <random>

#include "atnet/gaussian.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"

namespace atnet::graph {
namespace {

struct Simulated {
  Network2 network;
  std::vector<Pose2> truth;
  std::vector<std::string> wrong;  // names of the planted wrong closures
};

// A robot driving 3 laps of a 10 × 10 square, 10 steps a side (120 poses), with loop closures
// to the same place one lap earlier. Odometry's true covariance is To, closures' Tc; they are
// declared as To / odo_factor and Tc / closure_factor, so the true scales are the factors.
Simulated simulate(std::uint64_t seed, double odo_factor, double closure_factor, int wrong = 0) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  Simulated s;
  const int laps = 3, per_side = 10, per_lap = 4 * per_side;
  Pose2 p(0, 0, 0);
  for (int k = 0; k < laps * per_lap; ++k) {
    s.truth.push_back(p);
    const bool corner = (k + 1) % per_side == 0;
    p = compose(p, Pose2(1.0 + 0.05 * n01(rng), 0.02 * n01(rng), corner ? M_PI / 2 : 0.0));
  }
  Eigen::Matrix3d To;
  To << 0.02 * 0.02, 0.0001, 0, 0.0001, 0.01 * 0.01, 0, 0, 0, 0.005 * 0.005;
  const Eigen::Matrix3d Tc = Eigen::Vector3d(0.05 * 0.05, 0.05 * 0.05, 0.01 * 0.01).asDiagonal();
  auto draw = [&](const Pose2& a, const Pose2& b, const Eigen::Matrix3d& T) {
    const Pose2 rel = between(a, b);
    const Eigen::Vector3d d = T.llt().matrixL() * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
    return Pose2(rel.x + d(0), rel.y + d(1), rel.theta() + d(2));
  };
  const int n = static_cast<int>(s.truth.size());
  for (int k = 0; k < n; ++k) s.network.frame_id(std::to_string(k));
  for (int k = 0; k + 1 < n; ++k) {
    s.network.add_at("odo" + std::to_string(k), k, k + 1,
                     AT2{draw(s.truth[k], s.truth[k + 1], To), To / odo_factor});
  }
  for (int k = per_lap; k < n; ++k) {
    s.network.add_at("loop" + std::to_string(k), k - per_lap, k,
                     AT2{draw(s.truth[k - per_lap], s.truth[k], Tc), Tc / closure_factor});
  }
  for (int w = 0; w < wrong; ++w) {  // a closure to the wrong place, 3 m off
    const int a = 5 + 7 * w, b = a + 45;
    Pose2 z = draw(s.truth[a], s.truth[b], Tc);
    z = Pose2(z.x + 3.0, z.y - 2.0, z.theta());
    const std::string name = "wrong" + std::to_string(w);
    s.network.add_at(name, a, b, AT2{z, Tc / closure_factor});
    s.wrong.push_back(name);
  }
  return s;
}

// The NEES of relative(0, k) for a few k against the truth, summed (3 dof each).
double nees_sum(const Network2& net, const std::vector<Pose2>& truth, int* count) {
  auto e = estimate(net);
  EXPECT_TRUE(e.ok());
  auto m = Marginals<Pose2>::compute(net, e.value());
  EXPECT_TRUE(m.ok());
  double sum = 0.0;
  for (int k : {17, 55, 93, 119}) {
    auto r = m->relative(0, k);
    const Pose2 t = between(truth[0], truth[k]);
    Eigen::Vector3d d = r->mean.vector() - t.vector();
    d(2) = std::remainder(d(2), 2 * M_PI);
    sum += d.dot(r->cov.ldlt().solve(d));
    ++*count;
  }
  return sum;
}

TEST(Calibrate, RecoversMisdeclaredFactorsWithinTheirIntervalsAndFixesTheNees) {
  const double odo_factor = 4.0, closure_factor = 0.25;
  const int seeds = 20;
  int covered_odo = 0, covered_closure = 0, n_before = 0, n_after = 0;
  double nees_before = 0.0, nees_after = 0.0;
  for (int seed = 1; seed <= seeds; ++seed) {
    const auto s = simulate(seed, odo_factor, closure_factor);
    auto c = calibrate(s.network);
    ASSERT_TRUE(c.ok()) << c.error().message;
    ASSERT_TRUE(c->converged);
    ASSERT_EQ(c->groups.size(), 2u);
    const auto& odo = c->groups[0];
    const auto& cl = c->groups[1];
    EXPECT_EQ(odo.name, "odometry");
    EXPECT_EQ(odo.ats, 119);
    EXPECT_EQ(cl.ats, 80);
    ASSERT_TRUE(odo.estimable && cl.estimable);
    covered_odo += odo.ci95_low <= odo_factor && odo_factor <= odo.ci95_high;
    covered_closure += cl.ci95_low <= closure_factor && closure_factor <= cl.ci95_high;
    // Least squares: the redundancies add up to the degrees of freedom, and the calibrated χ²
    // equals them (Ω_g = r_g at convergence).
    EXPECT_NEAR(odo.redundancy + cl.redundancy, c->dof, 1e-6 * c->dof);
    EXPECT_NEAR(c->chi2_after, c->dof, 1e-3 * c->dof);
    EXPECT_TRUE(c->excluded.empty()) << c->excluded.front();
    nees_before += nees_sum(s.network, s.truth, &n_before);
    nees_after += nees_sum(c->network, s.truth, &n_after);
  }
  // 95% intervals: at most 4 misses in 20 has probability 0.997 for honest intervals.
  EXPECT_GE(covered_odo, 16);
  EXPECT_GE(covered_closure, 16);
  // The NEES summed over n queries of 3 dof is χ²(3n) for honest covariances.
  const double lo = chi2_quantile(0.025, 3 * n_after), hi = chi2_quantile(0.975, 3 * n_after);
  EXPECT_GE(nees_after, lo);
  EXPECT_LE(nees_after, hi);
  EXPECT_FALSE(nees_before >= lo && nees_before <= hi) << nees_before;
}

TEST(Calibrate, ExcludesWrongLoopClosuresByName) {
  const auto s = simulate(3, 4.0, 0.25, 2);
  auto c = calibrate(s.network);
  ASSERT_TRUE(c.ok()) << c.error().message;
  ASSERT_EQ(c->excluded.size(), 2u);
  for (const auto& w : s.wrong) {
    bool found = false;
    for (const auto& e : c->excluded) found = found || e.rfind(w + " ", 0) == 0;
    EXPECT_TRUE(found) << w;
  }
  EXPECT_GT(c->groups[0].ci95_high, 4.0);
  EXPECT_LT(c->groups[0].ci95_low, 4.0);
  EXPECT_GT(c->groups[1].ci95_high, 0.25);
  EXPECT_LT(c->groups[1].ci95_low, 0.25);
  // Without the exclusion the wrong closures inflate the closures' scale far past the truth.
  CalibrateOptions plain;
  plain.exclude_outliers = false;
  auto p = calibrate(s.network, plain);
  ASSERT_TRUE(p.ok());
  EXPECT_GT(p->groups[1].scale, 4 * 0.25);
}

TEST(Calibrate, ATreeHasNothingToEstimate) {
  auto s = simulate(1, 1.0, 1.0);
  Network2 tree;
  for (const auto& f : s.network.frames()) tree.frame_id(f.name);
  for (const auto& e : s.network.ats()) {
    if (e.name.rfind("odo", 0) == 0) tree.add_at(e.name, e.from, e.to, e.at);
  }
  CalibrateOptions o;
  o.groups = "odometry=rest";
  auto c = calibrate(tree, o);
  ASSERT_TRUE(c.ok()) << c.error().message;
  EXPECT_FALSE(c->groups[0].estimable);
  EXPECT_EQ(c->groups[0].scale, 1.0);
  EXPECT_TRUE(std::isnan(c->groups[0].ci95_low));
  EXPECT_EQ(c->dof, 0);
}

TEST(Calibrate, GroupSpecifications) {
  const auto s = simulate(1, 1.0, 1.0);
  auto g = at_groups(s.network, "near=distance<=1;far=distance>=40");
  ASSERT_TRUE(g.ok()) << g.error().message;
  EXPECT_EQ((*g)[0].ats.size(), 119u);
  EXPECT_EQ((*g)[1].ats.size(), 80u);
  auto by_name = at_groups(s.network, "loops=name:loop*; rest=rest");
  ASSERT_TRUE(by_name.ok());
  EXPECT_EQ((*by_name)[0].ats.size(), 80u);
  EXPECT_EQ((*by_name)[1].ats.size(), 119u);
  EXPECT_FALSE(at_groups(s.network, "a=tag:EDGE_SE2").ok());  // built in code: no tags
  EXPECT_NE(at_groups(s.network, "x=sideways").error().message.find("unknown rule"),
            std::string::npos);
  EXPECT_NE(at_groups(s.network, "a=rest;a=consecutive").error().message.find("twice"),
            std::string::npos);
  EXPECT_NE(at_groups(s.network, "nonsense").error().message.find("NAME=RULE"),
            std::string::npos);
  EXPECT_NE(at_groups(s.network, "a=consecutive;b=distance>=1000").error().message.find(
                "matches no AT"),
            std::string::npos);
}

}  // namespace
}  // namespace atnet::graph
