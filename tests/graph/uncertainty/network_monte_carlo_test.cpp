// The network Monte Carlo against closed forms: a chain without angular error is linear, so the
// sampled covariance of its end must be the sum of the ATs' covariances within sampling error.
#include "atnet/graph/uncertainty/network_monte_carlo.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "atnet/monte_carlo.hpp"

namespace atnet::graph {
namespace {

Network2 chain(int n) {
  Network2 net;
  for (int i = 0; i <= n; ++i) net.add_frame(std::to_string(i), Pose2(i, 0, 0));
  for (int i = 0; i < n; ++i) {
    Eigen::Matrix3d C = Eigen::Vector3d(0.01, 0.04, 0.0).asDiagonal();
    C(0, 1) = C(1, 0) = 0.005;
    net.add_at("", i, i + 1, AT2{Pose2(1, 0, 0), C}).value();
  }
  return net;
}

TEST(NetworkMonteCarlo, ALinearChainSamplesTheSumOfItsCovariances) {
  const Network2 net = chain(5);
  for (McAnswer answer : {McAnswer::kGlobal, McAnswer::kReduce}) {
    NetworkMonteCarloOptions o;
    o.answer = answer;
    o.max_draws = 4000;
    o.threads = 2;
    const auto r = network_monte_carlo(net, 0, 5, o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    ASSERT_EQ(r->samples.size(), 4000u);
    EXPECT_EQ(r->draws, 4000u);
    EXPECT_EQ(r->failed, 0u);
    const auto m = sample_moments<Pose2>(r->samples, Pose2(5, 0, 0));
    const double n = 4000;
    // Var(x) = 0.05, Var(y) = 0.2, Cov = 0.025; standard error of a variance s²·√(2/n).
    EXPECT_NEAR(m.at.cov(0, 0), 0.05, 5 * 0.05 * std::sqrt(2 / n));
    EXPECT_NEAR(m.at.cov(1, 1), 0.2, 5 * 0.2 * std::sqrt(2 / n));
    EXPECT_NEAR(m.at.cov(0, 1), 0.025, 5 * std::sqrt(0.05 * 0.2 / n));
    EXPECT_NEAR(m.at.mean.x, 5.0, 5 * std::sqrt(0.05 / n));
  }
}

TEST(NetworkMonteCarlo, SamplesDoNotDependOnTheThreads) {
  const Network2 net = chain(3);
  NetworkMonteCarloOptions o;
  o.max_draws = 300;
  o.seed = 8;
  o.threads = 1;
  const auto one = network_monte_carlo(net, 0, 3, o);
  o.threads = 2;
  const auto two = network_monte_carlo(net, 0, 3, o);
  ASSERT_TRUE(one.ok() && two.ok());
  ASSERT_EQ(one->samples.size(), two->samples.size());
  for (std::size_t k = 0; k < one->samples.size(); ++k)
    EXPECT_EQ(one->samples[k].vector(), two->samples[k].vector());
}

TEST(NetworkMonteCarlo, FailedDrawsAreCountedWithTheirReason) {
  // K3,3: Delta-Y alone cannot reduce it, so every draw fails, and says why.
  Network2 n;
  for (int i = 0; i < 6; ++i) n.add_frame("k" + std::to_string(i));
  for (int i = 0; i < 3; ++i)
    for (int j = 3; j < 6; ++j)
      n.add_at("", i, j, AT2{Pose2(1, 0, 0), 0.01 * Eigen::Matrix3d::Identity()}).value();
  NetworkMonteCarloOptions o;
  o.answer = McAnswer::kReduce;
  o.reduce.strategy = ReduceStrategy::kDeltaY;
  o.max_draws = 20;
  const auto r = network_monte_carlo(n, 0, 1, o);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->draws, 20u);
  EXPECT_EQ(r->failed, 20u);
  EXPECT_TRUE(r->samples.empty());
  EXPECT_NE(r->first_failure.find("cannot finish"), std::string::npos) << r->first_failure;
}

TEST(NetworkMonteCarlo, ATimeBudgetStopsDrawing) {
  const Network2 net = chain(50);
  NetworkMonteCarloOptions o;
  o.max_draws = 100000000;  // a bound only: nothing is sized by it
  o.seconds = 0.2;
  std::size_t calls = 0;
  o.on_progress = [&](std::size_t, std::size_t planned) {
    ++calls;
    EXPECT_EQ(planned, 0u);
  };
  const auto r = network_monte_carlo(net, 0, 50, o);
  ASSERT_TRUE(r.ok());
  EXPECT_GE(r->draws, o.min_draws);
  EXPECT_LT(r->draws, 100000000u);
  EXPECT_EQ(calls, r->draws);
  EXPECT_LT(r->seconds, 5.0);
}

}  // namespace
}  // namespace atnet::graph
