// The solve request (atnet/tasks/solve_request.hpp): its reader against the values written out
// here, its refusals in the face's spelling, and its solves against the estimators called
// directly.
#include "atnet/tasks/solve_request.hpp"

#include <gtest/gtest.h>

#include <map>
#include <set>

#include "support/networks.hpp"

namespace atnet::tasks {
namespace {

using graph::FrameId;

// The options a face was given: values by name, flags by name, spelled "<name>".
struct Given {
  std::map<std::string, std::string> values;
  std::set<std::string> flags;
  GivenOptions options() const {
    GivenOptions g;
    g.text = [this](const std::string& n) -> std::optional<std::string> {
      auto it = values.find(n);
      if (it == values.end()) return std::nullopt;
      return it->second;
    };
    g.flag = [this](const std::string& n) { return flags.count(n) > 0; };
    g.spelled = [](const std::string& n) { return "<" + n + ">"; };
    return g;
  }
};

Expected<SolveRequest> read(const Given& g) { return read_solve_request(g.options()); }

TEST(SolveRequest, NothingGivenKeepsTheLibrarysDefaults) {
  auto r = read({});
  ASSERT_TRUE(r) << r.error().message;
  const graph::EstimateOptions e;
  const graph::RecursiveOptions rec;
  const graph::OutlierOptions out;
  EXPECT_EQ(r->estimate.initialisation, e.initialisation);
  EXPECT_EQ(r->estimate.algorithm, e.algorithm);
  EXPECT_EQ(r->estimate.loss, e.loss);
  EXPECT_EQ(r->estimate.max_iterations, e.max_iterations);
  EXPECT_EQ(r->estimate.threads, e.threads);
  EXPECT_EQ(r->recursive.relinearise_threshold, rec.relinearise_threshold);
  EXPECT_EQ(r->recursive.gate_probability, rec.gate_probability);
  EXPECT_FALSE(r->recursive.gate_loop_closures);
  EXPECT_EQ(r->outlier.probability, out.probability);
  EXPECT_EQ(r->backend, graph::Backend::kNative);
  EXPECT_FALSE(r->calibrate);
  EXPECT_FALSE(r->outliers);
  EXPECT_TRUE(r->reference.empty());
  EXPECT_EQ(r->spelled("gate"), "<gate>");
}

TEST(SolveRequest, EveryOptionReachesItsField) {
  Given g;
  g.values = {{"init", "chordal"},     {"algorithm", "lm"},
              {"robust", "cauchy"},    {"robust-scale", "2.5"},
              {"max-iterations", "7"}, {"threads", "2"},
              {"reference", "5"},      {"relinearise-threshold", "0.2"},
              {"relinearise-interval", "3"}, {"gate", "0.95"},
              {"groups", "all=rest"}};
  g.flags = {"calibrate"};
  auto r = read(g);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->estimate.initialisation, graph::Initialisation::kChordal);
  EXPECT_EQ(r->estimate.algorithm, graph::Algorithm::kLevenbergMarquardt);
  EXPECT_EQ(r->estimate.loss, graph::RobustLoss::kCauchy);
  EXPECT_EQ(r->estimate.loss_scale, 2.5);
  EXPECT_EQ(r->estimate.max_iterations, 7);
  EXPECT_EQ(r->estimate.threads, 2);
  EXPECT_EQ(r->reference, "5");
  EXPECT_EQ(r->recursive.relinearise_threshold, 0.2);
  EXPECT_EQ(r->recursive.relinearise_interval, 3);
  EXPECT_EQ(r->recursive.gate_probability, 0.95);
  EXPECT_TRUE(r->calibrate);
  EXPECT_EQ(r->groups, "all=rest");

  Given o;
  o.flags = {"outliers", "suspect-odometry"};
  o.values = {{"outlier-quantile", "0.9"}, {"outlier-noise", "data"}};
  auto q = read(o);
  ASSERT_TRUE(q) << q.error().message;
  EXPECT_TRUE(q->outliers);
  EXPECT_FALSE(q->outlier.trust_odometry);
  EXPECT_EQ(q->outlier.probability, 0.9);
  EXPECT_TRUE(q->outlier.scale_from_data);
  // The recursive method's online gate follows the same options.
  EXPECT_TRUE(q->recursive.gate_loop_closures);
  EXPECT_FALSE(q->recursive.trust_odometry);
}

TEST(SolveRequest, RefusalsNameTheOptionsAsTheFaceSpellsThem) {
  const std::vector<std::pair<Given, std::string>> cases = {
      {{{{"gate", "1.5"}}, {}}, "<gate> must be a probability in (0, 1)"},
      {{{{"gate", "0"}}, {}}, "<gate> must be a probability in (0, 1)"},
      {{{{"robust-scale", "x"}}, {}}, "option <robust-scale>: 'x' is not a number"},
      {{{{"robust-scale", "-1"}}, {}}, "<robust-scale> must be positive"},
      {{{{"max-iterations", "0"}}, {}}, "<max-iterations> must be a whole number from 1 to 1000000"},
      {{{{"max-iterations", "2.5"}}, {}}, "<max-iterations> must be a whole number from 1 to 1000000"},
      {{{{"threads", "300"}}, {}}, "<threads> must be a whole number from 1 to 256"},
      {{{{"relinearise-threshold", "-0.1"}}, {}}, "<relinearise-threshold> must be >= 0"},
      {{{{"relinearise-interval", "0"}}, {}}, "<relinearise-interval> must be a whole number >= 1"},
      {{{{"init", "spiral"}}, {}}, "<init> must be auto, file, tree, chordal or certified"},
      {{{{"groups", "all=rest"}}, {}}, "<groups> goes with <calibrate>"},
      {{{}, {"suspect-odometry"}}, "<suspect-odometry> goes with <outliers>"},
      {{{{"outlier-quantile", "0.9"}}, {}}, "<outlier-quantile> goes with <outliers>"},
      {{{{"outlier-quantile", "1"}}, {"outliers"}}, "<outlier-quantile> must be a probability in (0, 1)"},
      {{{{"robust", "huber"}}, {"outliers"}},
       "<outliers> replaces a robust loss (the truncation is its loss): drop <robust>"},
  };
  for (const auto& [given, message] : cases) {
    auto r = read(given);
    ASSERT_FALSE(r) << message;
    EXPECT_EQ(r.error().message, message);
  }
}

TEST(SolveRequest, SolveHoldsTheNamedReferenceAsTheEstimatorDoes) {
  test::SyntheticOptions so;
  so.frames = 40;
  so.loop_closures = 10;
  const auto syn = test::synthetic_network<Pose2>(so);
  const auto& net = syn.network;
  SolveRequest request;
  request.reference = net.frame(7).name;
  auto a = solve(net, request);
  ASSERT_TRUE(a) << a.error().message;
  graph::EstimateOptions direct;
  direct.reference = {FrameId{7}};
  auto b = graph::estimate(net, direct);
  ASSERT_TRUE(b);
  ASSERT_EQ(a->poses.size(), b->poses.size());
  for (std::size_t k = 0; k < a->poses.size(); ++k) {
    EXPECT_EQ(a->poses[k].x, b->poses[k].x);
    EXPECT_EQ(a->poses[k].theta(), b->poses[k].theta());
  }
  EXPECT_EQ(a->reference, std::vector<FrameId>{7});
  auto free0 = solve(net, SolveRequest{});
  ASSERT_TRUE(free0);
  EXPECT_EQ(free0->reference, graph::default_reference(net));
  EXPECT_NE(free0->reference, a->reference);

  request.reference = "nope";
  auto bad = solve(net, request);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().message, "no frame named 'nope' (reference)");
}

TEST(SolveRequest, CalibrationInPlaceTellsAUsageErrorFromAFailure) {
  test::SyntheticOptions so;
  so.frames = 60;
  so.loop_closures = 20;
  auto net = test::synthetic_network<Pose2>(so).network;
  const auto before = net.at(0).at.cov;
  SolveRequest request;
  bool usage = true;
  auto none = calibrate_in_place(net, request, &usage);  // not asked: nothing changes
  ASSERT_TRUE(none);
  EXPECT_TRUE(none->summary.empty());
  EXPECT_FALSE(usage);
  EXPECT_EQ(net.at(0).at.cov, before);

  request.calibrate = true;
  request.groups = "odd=nothing-like-this";
  auto bad = calibrate_in_place(net, request, &usage);
  ASSERT_FALSE(bad);
  EXPECT_TRUE(usage);
  EXPECT_EQ(bad.error().message.rfind("groups: ", 0), 0u) << bad.error().message;

  request.groups = graph::kDefaultGroups;
  auto copy = net;
  auto done = calibrate_in_place(net, request, &usage);
  ASSERT_TRUE(done) << done.error().message;
  EXPECT_FALSE(usage);
  // The network is the calibration's, and the summary names its groups' scales.
  graph::CalibrateOptions co;
  auto direct = graph::calibrate(copy, co);
  ASSERT_TRUE(direct);
  EXPECT_EQ(done->summary, calibration_summary(direct.value()));
  EXPECT_EQ(net.at(0).at.cov, direct->network.at(0).at.cov);
  EXPECT_NE(done->summary.find("odometry x"), std::string::npos);
}

TEST(SolveRequest, RemovingOutliersLeavesTheNetworkWithoutTheFalseAts) {
  test::SyntheticOptions so;
  so.frames = 80;
  so.loop_closures = 25;
  auto net = test::synthetic_network<Pose2>(so).network;
  const int clean_ats = net.at_count();
  // Three false loop closures, metres off, with the covariance of a real one.
  const auto cov = net.at(net.at_count() - 1).at.cov;
  for (int k = 0; k < 3; ++k) {
    auto r = net.add_at("false" + std::to_string(k), 5 + 20 * k, 40 + 10 * k,
                        AT2{Pose2(8.0 + k, -6.0, 2.0), cov});
    ASSERT_TRUE(r);
  }
  SolveRequest request;
  request.outliers = true;
  auto direct = graph::estimate_without_outliers(net, graph::EstimateOptions{}, request.outlier);
  ASSERT_TRUE(direct);
  auto rep = remove_outliers(net, request);
  ASSERT_TRUE(rep) << rep.error().message;
  // The three false ones among those rejected (a real closure past the 0.99 quantile may join
  // them), each named by the AT and its frames as the network has them.
  ASSERT_EQ(rep->rejected.size(), direct->outliers.size());
  std::set<std::string> names;
  for (std::size_t k = 0; k < rep->rejected.size(); ++k) {
    const auto& r = rep->rejected[k];
    names.insert(r.name);
    EXPECT_GT(r.chi2, r.threshold);
    EXPECT_EQ(r.chi2, direct->outliers[k].chi2);
  }
  for (int k = 0; k < 3; ++k) EXPECT_TRUE(names.count("false" + std::to_string(k))) << k;
  EXPECT_EQ(net.at_count(), clean_ats + 3 - static_cast<int>(rep->rejected.size()));
  EXPECT_EQ(rep->judged + rep->trusted, clean_ats + 3);
  EXPECT_EQ(rep->trusted, direct->trusted);
  const auto lines = outlier_lines("f.g2o", rep.value());
  EXPECT_EQ(lines[0].rfind("f.g2o: " + std::to_string(rep->rejected.size()) +
                               " false ATs rejected of " + std::to_string(rep->judged),
                           0),
            0u)
      << lines[0];
  EXPECT_NE(lines[0].find("'false1' (" + net.frame(25).name + " -> " + net.frame(50).name),
            std::string::npos)
      << lines[0];
  // The network left starts at the optimum: a solve from its poses does not move them.
  auto again = solve(net, SolveRequest{});
  ASSERT_TRUE(again);
  EXPECT_NEAR(again->chi2_final, direct->estimate.chi2_final, 1e-9 * direct->estimate.chi2_final);
}

}  // namespace
}  // namespace atnet::tasks
