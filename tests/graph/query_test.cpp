// The query face (graph/query.hpp) against independent answers: on a series-parallel network
// without angular error the batch estimator, the series-parallel reducer's closed form and the
// recursive estimator (exact in a linear map) are three different computations of one answer;
// on a chain without angular error the unscented transform is exact and equals first-order
// compounding (Eqs. 3-5); the warnings are the solution's, then each answer's own.
#include "atnet/graph/query.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "support/networks.hpp"

namespace atnet::graph {
namespace {


void expect_same(const AT2& a, const AT2& b, double tol) {
  EXPECT_LT(minus(a.mean, b.mean).norm(), tol) << a.mean.vector().transpose() << " vs "
                                               << b.mean.vector().transpose();
  EXPECT_LT((a.cov - b.cov).norm(), tol * std::max(1.0, b.cov.norm())) << a.cov << "\nvs\n" << b.cov;
}

TEST(Query, GlobalReduceAndRecursiveAgreeWithoutAngularError) {
  const Network2 n = test::series_parallel();
  const std::vector<std::pair<FrameId, FrameId>> pairs = {{0, 3}, {1, 3}, {3, 0}, {0, 1}};
  QueryOptions<Pose2> o;
  std::vector<QueryResult<Pose2>> by;
  for (QueryMethod m : {QueryMethod::kGlobal, QueryMethod::kReduce, QueryMethod::kRecursive}) {
    o.method = m;
    auto r = query(n, pairs, o);
    ASSERT_TRUE(r.ok()) << word(m) << ": " << r.error().message;
    ASSERT_EQ(r->answers.size(), pairs.size());
    for (std::size_t k = 0; k < pairs.size(); ++k) {
      EXPECT_EQ(r->answers[k].from, pairs[k].first);
      EXPECT_EQ(r->answers[k].to, pairs[k].second);
    }
    by.push_back(std::move(r).value());
  }
  // The reducer's closed form for a → d: ((A ⊕ B) ⊗ C) ⊕ D.
  const AT2 AB = compound(n.at(0).at, n.at(1).at);
  const AT2 ad = compound(merge(AB, n.at(2).at).value(), n.at(3).at);
  expect_same(by[1].answers[0].at, ad, 1e-12);
  EXPECT_NE(by[1].answers[0].expression.find("\u2297"), std::string::npos) << by[1].answers[0].expression;
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    SCOPED_TRACE(k);
    expect_same(by[0].answers[k].at, by[1].answers[k].at, 1e-9);
    expect_same(by[2].answers[k].at, by[1].answers[k].at, 1e-9);
    EXPECT_TRUE(by[0].answers[k].expression.empty());
  }
  // A frame relative to itself: the global answer is exact; the reducer refuses the question.
  o.method = QueryMethod::kGlobal;
  EXPECT_LT(query(n, {{2, 2}}, o)->answers[0].at.cov.norm(), 1e-12);
  o.method = QueryMethod::kReduce;
  EXPECT_FALSE(query(n, {{2, 2}}, o).ok());
}

TEST(Query, UnscentedAnswersChainsAndSaysWhereThereIsNone) {
  Network2 n;
  for (const char* f : {"a", "b", "c"}) EXPECT_TRUE(n.add_frame(f).ok());
  Eigen::Matrix3d C = Eigen::Vector3d(0.01, 0.02, 0.0).asDiagonal();
  C(0, 1) = C(1, 0) = 0.005;
  EXPECT_TRUE(n.add_at("A", 0, 1, AT2{Pose2(1.0, 0.2, 0.4), C}).ok());
  EXPECT_TRUE(n.add_at("B", 2, 1, AT2{Pose2(0.5, -0.3, 0.1), 2.0 * C}).ok());  // c → b: reversed
  QueryOptions<Pose2> o;
  o.method = QueryMethod::kUnscented;
  auto r = query(n, {{0, 2}}, o);
  ASSERT_TRUE(r.ok()) << r.error().message;
  expect_same(r->answers[0].at, compound(n.at(0).at, reverse(n.at(1).at)), 1e-12);
  EXPECT_EQ(r->answers[0].expression, "A \u2295 B^R");
  // A loop: no chain, and the message names the method, not a command-line flag.
  EXPECT_TRUE(n.add_at("L", 0, 2, AT2{Pose2(1.3, 0.6, 0.3), C}).ok());
  auto loop = query(n, {{0, 2}}, o);
  ASSERT_FALSE(loop.ok());
  EXPECT_NE(loop.error().message.find("the unscented method answers chains"), std::string::npos)
      << loop.error().message;
  EXPECT_EQ(loop.error().message.find("--"), std::string::npos) << loop.error().message;
  EXPECT_FALSE(query(n, {{0, 7}}, o).ok());
}

TEST(Query, WarningsAreTheSolutionsThenEachAnswersOwn) {
  // A chain whose far end has 3 × 6° = 10.4° of angular standard deviation, past the 8° limit.
  Network2 n;
  for (const char* f : {"0", "1", "2", "3"}) EXPECT_TRUE(n.add_frame(f).ok());
  const double s = 6.0 * M_PI / 180;
  for (int k = 0; k < 3; ++k)
    EXPECT_TRUE(n.add_at("", k, k + 1, AT2{Pose2(1, 0, 0.1), Eigen::Vector3d(0.01, 0.01, s * s).asDiagonal()}).ok());
  QueryOptions<Pose2> o;
  o.estimate.max_iterations = 1;
  o.estimate.initialisation = Initialisation::kFile;  // (a tree: converges in one step anyway)
  auto r = query(n, {{0, 1}, {0, 3}}, o);
  ASSERT_TRUE(r.ok()) << r.error().message;
  const auto& near = r->answers[0].warnings;
  const auto& far = r->answers[1].warnings;
  ASSERT_EQ(far.size(), r->solution_warnings.size() + 1);
  EXPECT_EQ(near.size(), r->solution_warnings.size());
  for (std::size_t k = 0; k < r->solution_warnings.size(); ++k) EXPECT_EQ(far[k], r->solution_warnings[k]);
  EXPECT_NE(far.back().find("3 relative to 0"), std::string::npos) << far.back();
}

}  // namespace
}  // namespace atnet::graph
