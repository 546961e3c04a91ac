// The compare study (graph/compare.hpp): its rows against independent answers — on a
// series-parallel network without angular error the global estimate, the reducer's closed form
// and the recursive estimator are three computations of one answer; the Mahalanobis distance and
// covariance difference against their definitions; the Wheatstone bridge of Fig. 3 shows the
// reducer's other answers; Monte Carlo as asked.
#include "atnet/graph/compare.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "atnet/first_order_test.hpp"
#include "atnet/io/network_io.hpp"
#include "atnet/monte_carlo.hpp"
#include "support/networks.hpp"

namespace atnet::graph {
namespace {


std::vector<std::string> methods(const Comparison<Pose2>& c) {
  std::vector<std::string> out;
  for (const auto& r : c.rows) out.push_back(r.method);
  return out;
}

TEST(Compare, EveryMethodGivesTheOneLinearAnswerOnASeriesParallelNetwork) {
  const Network2 n = test::series_parallel();
  auto c = compare(n, 0, 3);
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(methods(*c), (std::vector<std::string>{"global", "reduce (auto)", "recursive online",
                                                   "recursive"}));
  // The reducer's closed form ((A ⊕ B) ⊗ C) ⊕ D, which every row must equal.
  const AT2 ad = compound(merge(compound(n.at(0).at, n.at(1).at), n.at(2).at).value(), n.at(3).at);
  for (const auto& r : c->rows) {
    SCOPED_TRACE(r.method);
    ASSERT_TRUE(r.at) << r.note;
    EXPECT_LT(minus(r.at->mean, ad.mean).norm(), 1e-9);
    EXPECT_LT((r.at->cov - ad.cov).norm(), 1e-9 * ad.cov.norm());
    EXPECT_LT(r.mahalanobis_to_global, 1e-6);
    EXPECT_LT(r.covariance_relative_difference, 1e-8);
  }
  ASSERT_TRUE(c->rows[1].reduction);
  EXPECT_EQ(c->rows[1].reduction->kind, ReductionKind::kSeriesParallel);
  EXPECT_TRUE(c->rows[1].note.empty());
  EXPECT_FALSE(c->rows[2].note.empty());
  EXPECT_FALSE(c->monte_carlo);
  EXPECT_FALSE(c->first_order_test);
}

TEST(Compare, DistancesToTheGlobalAnswerFollowTheirDefinitions) {
  auto r = io::read_network<Pose2>(std::string(ATNET_DATA_DIR) + "/fig3.atn");
  ASSERT_TRUE(r) << r.error().message;
  const Network2& n = r->network;
  const FrameId w = *n.find_frame("w"), u = *n.find_frame("u");
  auto c = compare(n, w, u);
  ASSERT_TRUE(c) << c.error().message;
  // The bridge needs Delta-Y: the other Delta-Y sides and deletion alone are rows of their own.
  EXPECT_EQ(methods(*c), (std::vector<std::string>{"global", "reduce (auto)",
                                                   "reduce (auto, consistent Delta-Y)",
                                                   "reduce (delete)", "recursive online",
                                                   "recursive"}));
  const AT2& g = *c->rows[0].at;
  for (const auto& row : c->rows) {
    SCOPED_TRACE(row.method);
    ASSERT_TRUE(row.at) << row.note;
    const Eigen::Vector3d d = minus(row.at->mean, g.mean);
    EXPECT_NEAR(row.mahalanobis_to_global, std::sqrt(d.dot(g.cov.inverse() * d)), 1e-9);
    EXPECT_NEAR(row.covariance_relative_difference, (row.at->cov - g.cov).norm() / g.cov.norm(),
                1e-12);
  }
  ReduceOptions plain;
  plain.strategy = ReduceStrategy::kDelete;
  auto deleted = reduce(n, w, u, plain);
  ASSERT_TRUE(deleted);
  EXPECT_EQ(c->rows[3].at->cov, deleted->at.cov);
  EXPECT_GT(c->rows[3].covariance_relative_difference, 1e-6);  // deletion loses information
}

TEST(Compare, MonteCarloAsAskedAndTheFirstOrderTestOfItsSample) {
  const Network2 n = test::series_parallel();
  CompareOptions<Pose2> o;
  o.monte_carlo.max_draws = 300;
  o.monte_carlo.seed = 7;
  std::size_t progress = 0;
  o.monte_carlo.on_progress = [&](std::size_t, std::size_t) { ++progress; };
  int steps = 0;
  o.after_each = [&](AtId, const StepReport&, const RecursiveEstimator<Pose2>&) { ++steps; };
  bool freed = false;
  o.after_global = [&] { freed = true; };
  auto c = compare(n, 0, 3, o);
  ASSERT_TRUE(c) << c.error().message;
  ASSERT_TRUE(c->monte_carlo);
  EXPECT_EQ(c->monte_carlo->draws, 300u);
  EXPECT_EQ(progress, 300u);
  EXPECT_EQ(steps, n.at_count());
  EXPECT_TRUE(freed);
  const auto& last = c->rows.back();
  EXPECT_EQ(last.method, "monte carlo");
  ASSERT_TRUE(last.at);
  EXPECT_EQ(last.note.rfind("300 draws in ", 0), 0u) << last.note;
  // The same draws made directly: the row is their sample moments.
  NetworkMonteCarloOptions mo = o.monte_carlo;
  mo.on_progress = {};
  auto direct = network_monte_carlo(n, 0, 3, mo);
  ASSERT_TRUE(direct);
  const auto moments = sample_moments<Pose2>(direct->samples, c->rows[0].at->mean);
  EXPECT_LT(minus(last.at->mean, moments.at.mean).norm(), 1e-12);
  EXPECT_LT((last.at->cov - moments.at.cov).norm(), 1e-12 * moments.at.cov.norm());
  ASSERT_TRUE(c->first_order_test);
  const auto t = test_first_order<Pose2>(*c->rows[0].at, direct->samples);
  EXPECT_EQ(c->first_order_test->samples, 300u);
  EXPECT_EQ(c->first_order_test->passed(), t.passed());
  EXPECT_EQ(c->first_order_test->mean_nees, t.mean_nees);
}

TEST(Compare, AFailedMethodIsItsRowsNoteAndAFailedGlobalAnswerAnError) {
  Network2 n = test::series_parallel();
  // e: joined to the rest by no AT; the recursive map never reaches it.
  ASSERT_TRUE(n.add_frame("e").ok());
  ASSERT_TRUE(n.add_frame("f").ok());
  ASSERT_TRUE(n.add_at("E", 4, 5, AT2{Pose2(1, 0, 0), Eigen::Matrix3d::Identity() * 0.01}).ok());
  auto c = compare(n, 0, 4);
  EXPECT_FALSE(c);  // different components: no global answer
  CompareOptions<Pose2> o;
  o.solve = [](const Network2&, const EstimateOptions&) -> Expected<Estimate<Pose2>> {
    return Error{"the backend refused"};
  };
  auto refused = compare(test::series_parallel(), 0, 3, o);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().message, "the backend refused");
}

}  // namespace
}  // namespace atnet::graph
