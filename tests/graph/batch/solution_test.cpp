#include "atnet/graph/batch/solution.hpp"

#include <gtest/gtest.h>

#include <thread>

#include "atnet/io/network_io.hpp"
#include "support/networks.hpp"

namespace atnet::graph {
namespace {

Pose2 p2(double x, double y, double t) { return Pose2(x, y, t); }

// Two ATs in series: the solution's AT between the ends must be the paper's compounding of the
// two (closed form, libat), since a tree is solved exactly.
TEST(Solution, AnswersByNameWithTheCompoundOfASeriesChain) {
  Network2 n;
  ApproxTransform<Pose2> a{p2(1.0, 0.5, 0.3), Eigen::Vector3d(0.04, 0.02, 0.01).asDiagonal()};
  ApproxTransform<Pose2> b{p2(2.0, -0.4, -0.7), Eigen::Vector3d(0.03, 0.05, 0.02).asDiagonal()};
  b.cov(0, 1) = b.cov(1, 0) = 0.01;
  const FrameId w = n.frame_id("w"), r1 = n.frame_id("r1"), r2 = n.frame_id("r2");
  ASSERT_TRUE(n.add_at("A", w, r1, a).ok());
  ASSERT_TRUE(n.add_at("B", r1, r2, b).ok());
  auto s = Solution2::solve(n);
  ASSERT_TRUE(s.ok()) << s.error().message;
  EXPECT_EQ(s->estimate().initialisation, Initialisation::kChordal);  // no vertices: auto
  auto r = s->relative("w", "r2");
  ASSERT_TRUE(r.ok()) << r.error().message;
  const auto expected = compound(a, b);
  EXPECT_LT((r->mean.vector() - expected.mean.vector()).norm(), 1e-9);
  EXPECT_LT((r->cov - expected.cov).norm(), 1e-9);
  auto c = s->covariance("r2");  // relative to the reference frame w
  ASSERT_TRUE(c.ok());
  EXPECT_LT((c.value() - expected.cov).norm(), 1e-9);
  auto p = s->pose("r1");
  ASSERT_TRUE(p.ok());
  EXPECT_LT((p->vector() - a.mean.vector()).norm(), 1e-9);
}

TEST(Solution, NamesAndIdsAreChecked) {
  const auto syn = test::synthetic_network<Pose2>({.frames = 20, .loop_closures = 5});
  auto s = Solution2::solve(syn.network);
  ASSERT_TRUE(s.ok()) << s.error().message;
  auto bad = s->relative("0", "no-such-frame");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("no frame named 'no-such-frame'"), std::string::npos);
  const std::string first = syn.network.frame(0).name;
  EXPECT_FALSE(s->relative(0, 20).ok());
  EXPECT_FALSE(s->relative(-1, 3).ok());
  EXPECT_NE(s->pose(20).error().message.find("out of range"), std::string::npos);
  EXPECT_FALSE(s->covariance(99).ok());
  // Many pairs: a bad name spoils only its own answer, the others equal single queries.
  const std::string f3 = syn.network.frame(3).name, f17 = syn.network.frame(17).name;
  auto many = s->relative({{first, f17}, {first, "nope"}, {f3, f17}});
  ASSERT_EQ(many.size(), 3u);
  ASSERT_TRUE(many[0].ok());
  EXPECT_FALSE(many[1].ok());
  ASSERT_TRUE(many[2].ok());
  auto single = s->relative(f3, f17);
  ASSERT_TRUE(single.ok());
  EXPECT_LT((many[2]->cov - single->cov).norm(), 1e-12);
}

// The options of the solve (here a robust loss) are the options of the marginals: the
// solution's answer equals Marginals computed with the same options, and not those without.
TEST(Solution, MarginalsUseTheSolvesOptions) {
  auto syn = test::synthetic_network<Pose2>({.frames = 40, .loop_closures = 12, .seed = 3});
  // One wrong loop closure, so the robust weights differ from 1.
  auto& bad = syn.network.ats().back();
  bad.at.mean = Pose2(bad.at.mean.x + 3.0, bad.at.mean.y, bad.at.mean.theta());
  EstimateOptions o;
  o.loss = RobustLoss::kCauchy;
  auto s = Solution2::solve(syn.network, o);
  ASSERT_TRUE(s.ok());
  auto robust = Marginals<Pose2>::compute(syn.network, s->estimate(), o);
  auto plain = Marginals<Pose2>::compute(syn.network, s->estimate(), EstimateOptions{});
  ASSERT_TRUE(robust.ok() && plain.ok());
  auto r = s->relative(0, 39);
  ASSERT_TRUE(r.ok());
  EXPECT_LT((r->cov - robust->relative(0, 39)->cov).norm(), 1e-12 * r->cov.norm());
  EXPECT_GT((r->cov - plain->relative(0, 39)->cov).norm(), 1e-6 * r->cov.norm());
}

TEST(Solution, ConcurrentQueriesShareOneFactorisation) {
  const auto syn = test::synthetic_network<Pose3>({.frames = 60, .loop_closures = 20});
  auto s = Solution3::solve(syn.network);
  ASSERT_TRUE(s.ok());
  // Two threads asking many pairs at once (the first queries build the shared factorisation),
  // against the same pairs asked afterwards one at a time.
  std::vector<std::vector<ApproxTransform<Pose3>>> got(2);
  auto ask = [&](int t) {
    for (int k = 0; k < 60; ++k) got[t].push_back(s->relative((7 * k + t) % 60, (13 * k + 5) % 60 == (7 * k + t) % 60 ? 0 : (13 * k + 5) % 60).value());
  };
  std::thread t1(ask, 0), t2(ask, 1);
  t1.join();
  t2.join();
  for (int t = 0; t < 2; ++t) {
    for (int k = 0; k < 60; ++k) {
      const int a = (7 * k + t) % 60, b = (13 * k + 5) % 60 == a ? 0 : (13 * k + 5) % 60;
      EXPECT_EQ((got[t][k].cov - s->relative(a, b)->cov).norm(), 0.0) << t << " " << k;
    }
  }
  auto m = s->marginals();
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m.value(), s->marginals().value());  // computed once
}

TEST(Solution, WrapsAnEstimateMadeElsewhereOnlyIfItFits) {
  const auto syn = test::synthetic_network<Pose2>({.frames = 10, .loop_closures = 2});
  auto e = estimate(syn.network);
  ASSERT_TRUE(e.ok());
  auto net = std::make_shared<const Network2>(syn.network);
  EXPECT_TRUE(Solution2::of(net, e.value()).ok());
  auto short_estimate = e.value();
  short_estimate.poses.pop_back();
  EXPECT_FALSE(Solution2::of(net, short_estimate).ok());
}

TEST(Solution, AutoInitialisationTakesTheStartWithTheLowerChi2) {
  const std::string path = std::string(ATNET_DATA_DIR) + "/manhattan400.g2o";
  auto l = io::read_network<Pose2>(path);
  ASSERT_TRUE(l.ok()) << l.error().message;
  const std::vector<FrameId> ref = default_reference(l->network);
  auto chi2_of = [&](const Network2& n, Initialisation how) {
    auto p = initial_values(n, ref, how);
    EXPECT_TRUE(p.ok());
    return chi2(n, p.value());
  };
  // The file's odometry start against the chordal one: the lower χ² wins.
  Initialisation used = Initialisation::kAuto;
  auto start = initial_values(l->network, ref, Initialisation::kAuto, &used);
  ASSERT_TRUE(start.ok());
  const double file = chi2_of(l->network, Initialisation::kFile),
               chordal = chi2_of(l->network, Initialisation::kChordal);
  EXPECT_EQ(used, file < chordal ? Initialisation::kFile : Initialisation::kChordal);
  EXPECT_DOUBLE_EQ(chi2(l->network, start.value()), std::min(file, chordal));
  // An already optimised log keeps its poses.
  auto e = estimate(l->network, {.initialisation = Initialisation::kChordal});
  ASSERT_TRUE(e.ok());
  auto optimised = l->network;
  for (FrameId f = 0; f < optimised.frame_count(); ++f) optimised.frames()[f].initial = e->poses[f];
  ASSERT_LT(chi2(optimised, e->poses), chi2_of(optimised, Initialisation::kChordal));
  EXPECT_TRUE(initial_values(optimised, ref, Initialisation::kAuto, &used).ok());
  EXPECT_EQ(used, Initialisation::kFile);
  auto again = estimate(optimised);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->initialisation, Initialisation::kFile);
  // A log of edges only has no file start; a named start is taken as it is.
  auto bare = l->network;
  for (auto& f : bare.frames()) f.initial.reset();
  EXPECT_TRUE(initial_values(bare, ref, Initialisation::kAuto, &used).ok());
  EXPECT_EQ(used, Initialisation::kChordal);
  EXPECT_TRUE(initial_values(bare, ref, Initialisation::kSpanningTree, &used).ok());
  EXPECT_EQ(used, Initialisation::kSpanningTree);
}

TEST(TypedReader, RefusesTheOtherDimensionNamingTheFile) {
  const std::string path = std::string(ATNET_DATA_DIR) + "/manhattan400.g2o";
  auto three = io::read_network<Pose3>(path);
  ASSERT_FALSE(three.ok());
  EXPECT_NE(three.error().message.find(path + ": holds a 2-D network"), std::string::npos)
      << three.error().message;
  const std::string se3 =
      "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n"
      "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\n"
      "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1\n";
  auto two = io::parse_network<Pose2>(se3, "mem.g2o");
  ASSERT_FALSE(two.ok());
  EXPECT_NE(two.error().message.find("mem.g2o: holds a 3-D network"), std::string::npos)
      << two.error().message;
  auto ok3 = io::parse_network<Pose3>(se3, "mem.g2o");
  ASSERT_TRUE(ok3.ok()) << ok3.error().message;
  EXPECT_EQ(ok3->network.at_count(), 1);
  // A file that cannot be read keeps the reader's own message.
  auto missing = io::read_network<Pose2>("/nonexistent/x.g2o");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().message.find("/nonexistent/x.g2o"), std::string::npos);
}

}  // namespace
}  // namespace atnet::graph
