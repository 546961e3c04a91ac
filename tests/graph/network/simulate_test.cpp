// The Manhattan-world simulator against its own truth, by statistics written here: every AT's
// error from the true relation is a draw from its declared covariance.
#include "atnet/graph/network/simulate.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace atnet::graph {
namespace {

TEST(Simulate, ManhattanWorldAgreesWithItsTruth) {
  ManhattanOptions o;
  o.poses = 3000;
  o.seed = 4;
  o.sigma = {0.05, 0.02, 0.01};
  const auto w = manhattan_world(o);
  ASSERT_TRUE(w.ok()) << w.error().message;
  const Network2& n = w->network;
  EXPECT_EQ(n.frame_count(), 3000);
  EXPECT_EQ(n.at_count(), 2999 + w->loop_closures);
  EXPECT_GT(w->loop_closures, 100);
  EXPECT_TRUE(n.frame(0).fixed);
  // The truth: unit grid steps, headings multiples of 90°, ATs equal to the true relations.
  for (int k = 1; k < 3000; ++k) {
    const Pose2 d = between(*w->truth.frame(k - 1).initial, *w->truth.frame(k).initial);
    ASSERT_NEAR(d.x * d.x + d.y * d.y, 1.0, 1e-9);
    ASSERT_NEAR(std::remainder(d.theta(), M_PI / 2), 0.0, 1e-9);
  }
  // Whitened errors of the noisy ATs: per component mean 0 and variance 1 within 5 standard
  // errors; loop closures join frames more than 10 steps apart.
  Eigen::Vector3d sum = Eigen::Vector3d::Zero(), sum2 = Eigen::Vector3d::Zero();
  for (AtId k = 0; k < n.at_count(); ++k) {
    const auto& e = n.at(k);
    const Pose2 rel = between(*w->truth.frame(e.from).initial, *w->truth.frame(e.to).initial);
    EXPECT_LT((w->truth.at(k).at.mean.vector() - rel.vector()).norm(), 1e-9);
    const Eigen::Vector3d z = minus(e.at.mean, rel).cwiseQuotient(o.sigma);
    sum += z;
    sum2 += z.cwiseAbs2();
    if (k >= 2999) EXPECT_GT(e.to - e.from, 10);
  }
  const double m = n.at_count();
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(sum(i) / m, 0.0, 5.0 / std::sqrt(m));
    EXPECT_NEAR(sum2(i) / m, 1.0, 5.0 * std::sqrt(2.0 / m));
  }
  // Dead reckoning: frame k's initial pose is the compound of the noisy odometry.
  Pose2 p;
  for (int k = 1; k < 50; ++k) p = compose(p, n.at(k - 1).at.mean);
  EXPECT_LT((n.frame(49).initial->vector() - p.vector()).norm(), 1e-9);
}

TEST(Simulate, BadOptionsAreErrors) {
  ManhattanOptions o;
  o.poses = 0;
  EXPECT_FALSE(manhattan_world(o).ok());
  o.poses = 10;
  o.loop_closure_probability = 1.5;
  EXPECT_FALSE(manhattan_world(o).ok());
  o.loop_closure_probability = 0.5;
  o.sigma = {0.1, 0.0, 0.1};
  EXPECT_FALSE(manhattan_world(o).ok());
}

}  // namespace
}  // namespace atnet::graph
