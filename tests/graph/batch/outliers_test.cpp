// The robust solve (outliers.hpp) and the false closures it is tested on (simulate.hpp), against
// independent sources: the planted truth of which ATs are false, the ordinary solve of the
// network without them (a second solve path), each AT's χ² computed here from its residual, the
// tabulated χ² quantiles, and the recursive map's batch optimum.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>

#include "atnet/graph/options.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/network/noise.hpp"
#include "atnet/graph/batch/outliers.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/graph/network/residual.hpp"
#include "atnet/graph/network/simulate.hpp"
#include "atnet/io/network_io.hpp"
#include "atnet/monte_carlo.hpp"
#include "support/networks.hpp"
#include "support/shared_data.hpp"

namespace {

using namespace atnet;
using graph::AtId;

graph::Network2 manhattan(int poses, std::uint64_t seed) {
  graph::ManhattanOptions o;
  o.poses = poses;
  o.seed = seed;
  o.loop_closure_probability = 1.0;
  return graph::manhattan_world(o).value().network;
}

// The Manhattan world lifted to 3-D: the same true relations as rotations about z, each AT
// drawn from its covariance (σ 0.05 m in x y z, 0.01 rad about each axis).
graph::Network3 manhattan3(int poses, std::uint64_t seed) {
  graph::ManhattanOptions o;
  o.poses = poses;
  o.seed = seed;
  o.loop_closure_probability = 1.0;
  const auto w = graph::manhattan_world(o).value();
  graph::Network3 net;
  for (const auto& f : w.truth.frames()) (void)net.add_frame(f.name);
  net.frames()[0].fixed = true;
  Eigen::Matrix<double, 6, 1> sd;
  sd << 0.05, 0.05, 0.05, 0.01, 0.01, 0.01;
  const Pose3::Covariance C = sd.cwiseAbs2().asDiagonal();
  Rng rng(seed + 100);
  for (const auto& e : w.truth.ats()) {
    const Pose2 p = e.at.mean;
    const Pose3 rel(Eigen::Vector3d(p.x, p.y, 0.0),
                    Eigen::Quaterniond(Eigen::AngleAxisd(p.theta(), Eigen::Vector3d::UnitZ())));
    AT3 z{rel, C};
    z.mean = AtSampler<Pose3>(z).draw(rng);
    (void)net.add_at(e.name, e.from, e.to, z);
  }
  return net;
}

template <class Pose>
std::vector<char> keep_all_but(const graph::Network<Pose>& net, const std::vector<AtId>& out) {
  std::vector<char> keep(net.at_count(), 1);
  for (AtId k : out) keep[k] = 0;
  return keep;
}

// χ² of one AT at the poses, from its residual and the file's (or the covariance's) information.
template <class Pose>
double at_chi2(const graph::Edge<Pose>& e, const std::vector<Pose>& poses) {
  const auto err = graph::measurement_error(e.at.mean, poses[e.from], poses[e.to]);
  const typename Pose::Covariance W =
      e.file_noise ? e.file_noise->information
                   : graph::information_from_covariance(e.at.mean, e.at.cov,
                                                        graph::NoiseModel::kG2oLocal)
                         .value();
  return err.dot(W * err);
}

// The aims on a case with a known truth: every planted false AT is named; at most 2% of
// the real loop closures are rejected, each with its χ² past the threshold at the answer (the
// truncation's fixed point: a real AT rejected is one the noise model itself puts beyond it);
// the answer is the ordinary solve of the network kept (a second solve path), within 0.05 m rms
// of the clean network's optimum.
template <class Pose>
void expect_the_false_ones_named(const graph::CorruptedNetwork<Pose>& c,
                                 const graph::OutlierOptions& oo = {}) {
  auto r = graph::estimate_without_outliers(c.network, {}, oo);
  ASSERT_TRUE(r) << r.error().message;
  const std::set<AtId> planted(c.false_ats.begin(), c.false_ats.end());
  std::set<AtId> named;
  int real = 0, closures = 0;
  for (const auto& o : r->outliers) {
    named.insert(o.at);
    real += !planted.count(o.at);
  }
  for (AtId k = 0; k < c.network.at_count(); ++k)
    closures += !graph::is_odometry(c.network, k) && !planted.count(k);
  for (AtId k : planted) EXPECT_TRUE(named.count(k)) << c.network.at(k).name << " not named";
  EXPECT_LE(real, std::max(1, closures / 50)) << real << " of " << closures << " real rejected";
  for (const auto& o : r->outliers)
    EXPECT_GT(at_chi2(c.network.at(o.at), r->estimate.poses), r->threshold);
  // The answer is the ordinary solve of the ATs kept ...
  std::vector<char> keep(c.network.at_count(), 0);
  for (AtId k : r->kept) keep[k] = 1;
  const auto kept = graph::subnetwork(c.network, keep);
  ASSERT_EQ(r->inliers.at_count(), kept.at_count());
  for (AtId k = 0; k < kept.at_count(); ++k) EXPECT_EQ(r->inliers.at(k).name, kept.at(k).name);
  auto plain = graph::estimate(kept);
  ASSERT_TRUE(plain);
  EXPECT_NEAR(r->estimate.chi2_final, plain->chi2_final, 1e-6 * plain->chi2_final);
  // ... near the optimum of the network without the false ATs.
  std::vector<char> clean_keep(c.network.at_count(), 1);
  for (AtId k : planted) clean_keep[k] = 0;
  auto clean = graph::estimate(graph::subnetwork(c.network, clean_keep));
  ASSERT_TRUE(clean);
  double s = 0;
  for (graph::FrameId f = 0; f < c.network.frame_count(); ++f)
    s += (r->estimate.poses[f].translation() - clean->poses[f].translation()).squaredNorm();
  EXPECT_LT(std::sqrt(s / c.network.frame_count()), 0.05);
}

TEST(Outliers, TheThresholdIsTheTabulatedChi2Quantile) {
  // χ²(0.99) for 3 and 6 degrees of freedom (standard tables: 11.345, 16.812).
  auto w = manhattan(60, 3);
  auto r = graph::estimate_without_outliers(w);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->threshold, 11.345, 1e-3);
  test::SyntheticOptions so;
  so.frames = 40;
  so.loop_closures = 10;
  auto n3 = test::synthetic_network<Pose3>(so).network;
  auto r3 = graph::estimate_without_outliers(n3);
  ASSERT_TRUE(r3) << r3.error().message;
  EXPECT_NEAR(r3->threshold, 16.812, 1e-3);
}

TEST(Outliers, ACleanNetworkLosesNothingAndReachesTheSameOptimum) {
  for (std::uint64_t seed : {1, 2, 3}) {
    SCOPED_TRACE(seed);
    const auto net = manhattan(400, seed);
    auto plain = graph::estimate(net);
    auto r = graph::estimate_without_outliers(net);
    ASSERT_TRUE(plain && r);
    EXPECT_TRUE(r->outliers.empty());
    EXPECT_EQ(r->inliers.at_count(), net.at_count());
    EXPECT_NEAR(r->estimate.chi2_final, plain->chi2_final, 1e-6 * plain->chi2_final);
    EXPECT_TRUE(r->settled);
  }
}

TEST(Outliers, RandomLocalAndGroupedFalseClosuresAreNamed) {
  const auto net = manhattan(1000, 7);
  for (auto kind : {graph::FalseClosureKind::kRandom, graph::FalseClosureKind::kLocal,
                    graph::FalseClosureKind::kGrouped}) {
    for (double fraction : {0.1, 0.4}) {
      SCOPED_TRACE(graph::word(kind) + " " + std::to_string(fraction));
      graph::FalseClosureOptions fo;
      fo.kind = kind;
      fo.fraction = fraction;
      fo.seed = 11;
      fo.group_size = 5;
      auto c = graph::add_false_closures(net, fo);
      ASSERT_TRUE(c) << c.error().message;
      expect_the_false_ones_named(c.value());
    }
  }
}

// A case where the linear stages' verdicts (rotations, then translations) are the answer, not
// the nonlinear stage's: parking-garage (3-D, ../shared/data) with 10% false closures in groups
// of 10 that agree with each other. Without the linear candidate (either mutant in
// scripts/mutations.txt), 267 of the 462 false closures are named and 48 real ones rejected. The planted truth says which
// are false. Checked: at most 2% of the real closures rejected (#27's aim; measured 1 of
// 4,615), and at least 90% of the false ones named (measured 420 of 462: #27's aim for grouped
// ones, 95%, is not met here; the rest keep a truncated cost below the clean optimum's).
TEST(Outliers, WhereTheLinearStagesVerdictsWinTheyAreTheAnswer) {
  if (test::shared_data_dir().empty()) GTEST_SKIP() << "../shared/data is absent";
  auto garage = io::read_network<Pose3>(test::shared_file("3d/parking-garage.g2o"));
  ASSERT_TRUE(garage.ok()) << garage.error().message;
  graph::FalseClosureOptions fo;
  fo.kind = graph::FalseClosureKind::kGrouped;
  fo.fraction = 0.1;
  fo.seed = 1;
  auto c = graph::add_false_closures(garage->network, fo);
  ASSERT_TRUE(c) << c.error().message;
  auto r = graph::estimate_without_outliers(c->network);
  ASSERT_TRUE(r) << r.error().message;
  const std::set<AtId> planted(c->false_ats.begin(), c->false_ats.end());
  int named = 0, real = 0, closures = 0;
  for (const auto& o : r->outliers) (planted.count(o.at) ? named : real) += 1;
  for (AtId k = 0; k < c->network.at_count(); ++k)
    closures += !graph::is_odometry(c->network, k) && !planted.count(k);
  std::printf("[ info ] %d of %zu false closures named, %d of %d real ones rejected\n", named,
              planted.size(), real, closures);
  EXPECT_GE(named, 0.9 * static_cast<double>(planted.size()));
  EXPECT_LE(real, std::max(1, closures / 50));
}

// Each round of the settling cut short after one iteration: a set that settles on a round cut
// short is solved to its end, so the answer is still the kept network's optimum, with the same
// false ATs named.
TEST(Outliers, RoundsCutShortStillEndAtTheKeptNetworksOptimum) {
  graph::FalseClosureOptions fo;
  fo.fraction = 0.3;
  fo.seed = 5;
  auto c = graph::add_false_closures(manhattan(600, 3), fo);
  ASSERT_TRUE(c) << c.error().message;
  graph::OutlierOptions oo;
  oo.round_iterations = 1;
  oo.max_rounds = 60;
  expect_the_false_ones_named(c.value(), oo);
}

TEST(Outliers, EachRejectedAtCarriesItsChi2AtTheSolution) {
  graph::FalseClosureOptions fo;
  fo.fraction = 0.2;
  auto c = graph::add_false_closures(manhattan(300, 5), fo).value();
  auto r = graph::estimate_without_outliers(c.network).value();
  ASSERT_FALSE(r.outliers.empty());
  for (const auto& o : r.outliers) {
    EXPECT_NEAR(o.chi2, at_chi2(c.network.at(o.at), r.estimate.poses), 1e-9 * o.chi2);
    EXPECT_GT(o.chi2, o.threshold);
  }
  // ... and every AT kept is within it (the truncation's fixed point).
  for (AtId k : r.kept)
    if (!graph::is_odometry(c.network, k))
      EXPECT_LE(at_chi2(c.network.at(k), r.estimate.poses), r.threshold);
}

TEST(Outliers, OdometryIsTrustedUnlessMadeSuspect) {
  auto net = manhattan(300, 9);
  // A wrong odometry step: 3 m off.
  const AtId bad = 150;
  ASSERT_TRUE(graph::is_odometry(net, bad));
  net.ats()[bad].at.mean = compose(net.at(bad).at.mean, Pose2(3.0, 0.0, 0.0));
  auto trusted = graph::estimate_without_outliers(net).value();
  for (const auto& o : trusted.outliers) EXPECT_NE(o.at, bad);
  EXPECT_EQ(trusted.trusted, 299);
  graph::OutlierOptions suspect;
  suspect.trust_odometry = false;
  auto r = graph::estimate_without_outliers(net, {}, suspect).value();
  EXPECT_EQ(r.trusted, 0);
  // Which step of a stretch without loop closures is wrong, the ATs cannot tell: one odometry
  // AT of the stretch around the bad one goes, and with it the inconsistency.
  graph::FrameId lo = 0, hi = net.frame_count() - 1;
  for (const auto& e : net.ats()) {
    if (std::abs(e.from - e.to) == 1) continue;
    for (auto f : {e.from, e.to}) {
      if (f <= net.at(bad).from) lo = std::max(lo, f);
      if (f >= net.at(bad).to) hi = std::min(hi, f);
    }
  }
  ASSERT_EQ(r.outliers.size(), 1u);
  const auto& out = net.at(r.outliers[0].at);
  EXPECT_TRUE(graph::is_odometry(net, r.outliers[0].at));
  EXPECT_GE(std::min(out.from, out.to), lo);
  EXPECT_LE(std::max(out.from, out.to), hi);
  auto clean = graph::estimate(manhattan(300, 9)).value();
  EXPECT_LT(r.estimate.chi2_final, 1.5 * clean.chi2_final);
}

TEST(Outliers, ThreeDimensionalFalseClosuresAreNamed) {
  const auto net = manhattan3(600, 4);
  graph::FalseClosureOptions fo;
  fo.fraction = 0.2;
  auto c = graph::add_false_closures(net, fo);
  ASSERT_TRUE(c);
  expect_the_false_ones_named(c.value());
}
// A straight corridor of n odometry steps (1 m along x, σ per axis) from the reference frame,
// closed by one AT from its second frame to its last that is d metres too long (σc per axis):
// both ends of the closure free, so its prediction has the covariances of both and their
// cross-covariance. Along x the problem is linear: the closure's innovation against the m = n − 1
// steps it spans is d with variance σc² + mσ², so with it kept the χ² is Δ = d² / (σc² + mσ²),
// its own residual takes the share σc² / (σc² + mσ²) of d, and each step's the share
// σ² / (σc² + mσ²).
graph::Network2 long_corridor(int n, double sigma, double sigma_c, double d) {
  graph::Network2 net;
  for (int i = 0; i <= n; ++i) (void)net.add_frame("c" + std::to_string(i));
  net.frames()[0].fixed = true;
  const Pose2::Covariance step = Eigen::Vector3d::Constant(sigma * sigma).asDiagonal();
  const Pose2::Covariance closure = Eigen::Vector3d::Constant(sigma_c * sigma_c).asDiagonal();
  for (int i = 0; i < n; ++i)
    (void)net.add_at("o" + std::to_string(i), i, i + 1, AT2{Pose2(1.0, 0.0, 0.0), step});
  (void)net.add_at("loop", 1, n, AT2{Pose2(n - 1 + d, 0.0, 0.0), closure});
  return net;
}

// The map bends until the false closure and every step fit within c², so no AT's own χ² names
// it; against the prediction of the others (its leave-one-out χ², Δ above) it stands out, and
// taking it out lowers the truncated cost from Δ to c². Past the gate (the 0.999 quantile,
// 16.27) it goes; between c² and the gate, and below c², it stays.
TEST(Outliers, AClosureTheMapBendsToFitIsJudgedAgainstThePredictionOfTheOthers) {
  const int n = 21, m = n - 1;
  const double sigma = 0.1, sigma_c = 0.1, c2 = 11.345, gate = 16.266;
  const double spread = sigma_c * sigma_c + m * sigma * sigma;
  const double share = sigma_c * sigma_c / spread;
  for (double delta : {30.0, 14.0, 8.0}) {
    SCOPED_TRACE(delta);
    const double d = std::sqrt(delta * spread);
    const auto net = long_corridor(n, sigma, sigma_c, d);
    // (the premise: with it kept, the closure's χ² and every step's are within c²)
    ASSERT_LT(delta * share, c2);
    ASSERT_LT(delta * sigma * sigma / spread, c2);
    auto r = graph::estimate_without_outliers(net);
    ASSERT_TRUE(r) << r.error().message;
    if (delta > gate) {
      ASSERT_EQ(r->outliers.size(), 1u);
      EXPECT_EQ(net.at(r->outliers[0].at).name, "loop");
      // Without it the corridor is the odometry's: frame i at x = i, the closure d past its own.
      for (int i = 0; i <= n; ++i) EXPECT_NEAR(r->estimate.poses[i].x, i, 1e-9);
      EXPECT_NEAR(r->outliers[0].chi2, d * d / (sigma_c * sigma_c), 1e-6 * d * d);
      EXPECT_NEAR(r->estimate.chi2_final, 0.0, 1e-9);
    } else {
      EXPECT_TRUE(r->outliers.empty());
      EXPECT_NEAR(r->estimate.chi2_final, delta, 1e-6 * delta);
      EXPECT_NEAR(r->estimate.poses[1].x, 1.0, 1e-6);
      EXPECT_NEAR(r->estimate.poses[n].x, n + d * (1 - share), 1e-6);
    }
  }
}

TEST(Outliers, BadOptionsAndNetworksAreErrors) {
  const auto net = manhattan(50, 1);
  graph::OutlierOptions o;
  o.probability = 1.0;
  EXPECT_FALSE(graph::estimate_without_outliers(net, {}, o));
  o.probability = 0.99;
  o.mu_factor = 1.0;
  EXPECT_FALSE(graph::estimate_without_outliers(net, {}, o));
  o.mu_factor = 2.0;
  o.round_iterations = 0;
  EXPECT_FALSE(graph::estimate_without_outliers(net, {}, o));
  o.round_iterations = 10;
  o.gate_probability = 1.0;
  EXPECT_FALSE(graph::estimate_without_outliers(net, {}, o));
  o.gate_probability = 0.0;
  EXPECT_FALSE(graph::estimate_without_outliers(net, {}, o));
  o.gate_probability = 0.9;  // (looser than the threshold: the threshold's is used)
  EXPECT_TRUE(graph::estimate_without_outliers(net, {}, o));
  EXPECT_FALSE(graph::estimate_without_outliers(graph::Network2{}));
  // Without angular error an AT's χ² cannot be judged: said, not guessed.
  test::SyntheticOptions so;
  so.angular_error = false;
  auto r = graph::estimate_without_outliers(test::synthetic_network<Pose2>(so).network);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("cannot be sought"), std::string::npos);
}

TEST(FalseClosures, CountInformationOrderAndGroups) {
  const auto net = manhattan(400, 2);
  int closures = 0;
  for (AtId k = 0; k < net.at_count(); ++k) closures += !graph::is_odometry(net, k);
  graph::FalseClosureOptions fo;
  fo.kind = graph::FalseClosureKind::kGrouped;
  fo.fraction = 0.25;
  fo.group_size = 4;
  auto c = graph::add_false_closures(net, fo).value();
  EXPECT_EQ(static_cast<int>(c.false_ats.size()), static_cast<int>(std::lround(0.25 * closures)));
  EXPECT_EQ(c.network.at_count(), net.at_count() + static_cast<int>(c.false_ats.size()));
  std::set<AtId> planted(c.false_ats.begin(), c.false_ats.end());
  // Each comes right after the first AT that reaches its later frame (other false ATs aside):
  // the last original AT before it is that frame's first.
  std::vector<AtId> enters(c.network.frame_count(), -1);
  AtId last_original = -1;
  for (AtId k = 0; k < c.network.at_count(); ++k) {
    const auto& e = c.network.at(k);
    if (planted.count(k)) {
      ASSERT_GE(enters[e.from], 0) << e.name;
      ASSERT_GE(enters[e.to], 0) << e.name;
      EXPECT_EQ(std::max(enters[e.from], enters[e.to]), last_original) << e.name;
      continue;
    }
    last_original = k;
    for (auto f : {e.from, e.to})
      if (enters[f] < 0) enters[f] = k;
  }
  // The information of a real loop closure; groups share one relation on shifted frames.
  for (std::size_t k = 0; k < c.false_ats.size(); ++k) {
    const auto& e = c.network.at(c.false_ats[k]);
    bool copied = false;
    for (AtId j = 0; j < net.at_count(); ++j)
      copied = copied || (!graph::is_odometry(net, j) && net.at(j).at.cov == e.at.cov);
    EXPECT_TRUE(copied) << e.name;
  }
  int shared = 0;
  for (std::size_t k = 1; k < c.false_ats.size(); ++k) {
    const auto& a = c.network.at(c.false_ats[k - 1]);
    const auto& b = c.network.at(c.false_ats[k]);
    if (b.from == a.from + 1 && b.to == a.to + 1) {
      EXPECT_EQ(a.at.mean.vector(), b.at.mean.vector());
      ++shared;
    }
  }
  EXPECT_GE(shared, static_cast<int>(c.false_ats.size()) / 2);
  graph::FalseClosureOptions bad;
  bad.fraction = 1.5;
  EXPECT_FALSE(graph::add_false_closures(net, bad));
}

TEST(Outliers, TheRecursiveGateKeepsFalseClosuresOutOnline) {
  graph::FalseClosureOptions fo;
  fo.kind = graph::FalseClosureKind::kLocal;
  fo.fraction = 0.2;
  fo.seed = 3;
  auto c = graph::add_false_closures(manhattan(400, 4), fo).value();
  graph::RecursiveOptions ro;
  ro.gate_loop_closures = true;
  graph::ReplayReport rep;
  auto map = graph::replay(c.network, ro, {}, &rep);
  ASSERT_TRUE(map) << map.error().message;
  std::vector<AtId> rejected;
  for (const auto& o : rep.sensings) {
    ASSERT_TRUE(o.loop_closure);
    EXPECT_FALSE(o.applied);
    EXPECT_GT(o.distance_squared, o.threshold);
    EXPECT_EQ(o.name, c.network.at(o.at).name);
    rejected.push_back(o.at);
  }
  const std::set<AtId> planted(c.false_ats.begin(), c.false_ats.end());
  int named = 0;
  for (AtId k : rejected) named += planted.count(k);
  EXPECT_GE(named, static_cast<int>(0.9 * planted.size()));
  int closures = 0;
  for (AtId k = 0; k < c.network.at_count(); ++k)
    closures += !graph::is_odometry(c.network, k) && !planted.count(k);
  EXPECT_LE(static_cast<int>(rejected.size()) - named, std::max(1, closures / 20));
  // The map holds exactly the ATs it accepted, and after the final re-linearisation it is the
  // batch optimum of those.
  EXPECT_EQ(map->network().at_count(), c.network.at_count() - static_cast<int>(rejected.size()));
  ASSERT_TRUE(map->relinearise());
  auto batch = graph::estimate(graph::subnetwork(c.network, keep_all_but(c.network, rejected)));
  ASSERT_TRUE(batch);
  EXPECT_NEAR(map->chi2(), batch->chi2_final, 1e-6 * batch->chi2_final);
  // Without the gate every one of them is in the map.
  auto all = graph::replay(c.network, graph::RecursiveOptions{});
  ASSERT_TRUE(all);
  EXPECT_EQ(all->network().at_count(), c.network.at_count());
}

}  // namespace

namespace {

TEST(Outliers, TheNoiseScaleFromTheDataSeesThroughOverstatedCovariances) {
  // A log whose covariances are 100 times its noise (σ 10× overstated): false closures 1–5 m off
  // over a few steps hide inside them; with the scale the loop closures show, they do not.
  auto net = manhattan(1000, 12);
  for (auto& e : net.ats()) e.at.cov *= 100.0;
  graph::FalseClosureOptions fo;
  fo.kind = graph::FalseClosureKind::kLocal;
  fo.fraction = 0.2;
  fo.seed = 5;
  auto c = graph::add_false_closures(net, fo).value();
  const std::set<AtId> planted(c.false_ats.begin(), c.false_ats.end());
  auto named = [&](const graph::RobustEstimate<Pose2>& r) {
    int n = 0;
    for (const auto& o : r.outliers) n += planted.count(o.at);
    return n;
  };
  auto file = graph::estimate_without_outliers(c.network).value();
  graph::OutlierOptions data;
  data.scale_from_data = true;
  auto scaled = graph::estimate_without_outliers(c.network, {}, data).value();
  EXPECT_LT(named(file), static_cast<int>(planted.size()));
  EXPECT_EQ(named(scaled), static_cast<int>(planted.size()));
  // The scale found is the overstatement (the covariances' 100, within the median's spread).
  EXPECT_NEAR(std::log10(1.0 / scaled.noise_scale), 2.0, 0.3);
  EXPECT_NEAR(scaled.threshold, scaled.noise_scale * 11.345, 1e-3 * scaled.threshold);
  // The price: the median's own spread (and a noise model only as right as its shape) costs a
  // few real closures more than the file's threshold would (at most 5% here).
  int real = static_cast<int>(scaled.outliers.size()) - named(scaled), closures = 0;
  for (AtId k = 0; k < net.at_count(); ++k) closures += !graph::is_odometry(net, k);
  EXPECT_LE(real, std::max(1, closures / 20)) << real << " of " << closures;
}

}  // namespace
