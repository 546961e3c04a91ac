#include "atnet/graph/recursive/recursive.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <filesystem>
#include <numeric>

#include "atnet/gaussian.hpp"
#include "atnet/graph/network/simulate.hpp"
#include "atnet/monte_carlo.hpp"
#include "atnet/polar.hpp"
#include "factor/incremental_cholesky.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/graph/network/noise.hpp"
#include "atnet/graph/network/residual.hpp"
#include "atnet/graph/uncertainty/trust.hpp"
#include "atnet/io/network_io.hpp"
#include "support/shared_data.hpp"
#include "support/networks.hpp"
#include "support/recursive_logs.hpp"

namespace atnet::graph {
namespace {

using test::in_log_order;
using test::pose_gap;
using test::synthetic;

// Without angular error the problem is linear: after every AT the recursive estimate and the
// newest-to-first relation equal the batch estimator's on the ATs seen so far.
template <class Pose>
void equals_batch_after_every_step() {
  const auto s = synthetic<Pose>(60, 25, /*angular_error=*/false);
  int steps = 0;
  double worst_pose = 0.0, worst_cov = 0.0;
  auto rec = replay<Pose>(
      s.network, {}, [&](AtId, const StepReport& rep, const RecursiveEstimator<Pose>& r) {
        ++steps;
        const auto& net = r.network();
        auto batch = estimate(net);
        ASSERT_TRUE(batch.ok()) << batch.error().message;
        ASSERT_EQ(batch->reason, StopReason::kLinear);
        for (FrameId f = 0; f < net.frame_count(); ++f)
          worst_pose = std::max(worst_pose, pose_gap(r.pose(f), batch->poses[f]));
        auto m = Marginals<Pose>::compute(net, batch.value());
        ASSERT_TRUE(m.ok()) << m.error().message;
        const FrameId newest = rep.kind == StepKind::kMotion ? rep.frame : net.frame_count() - 1;
        for (FrameId a : {FrameId(0), FrameId(net.frame_count() / 2)}) {
          if (a == newest) continue;
          const auto want = m->relative(a, newest).value();
          const auto got = r.relative(a, newest).value();
          EXPECT_LT(pose_gap(got.mean, want.mean), 1e-9);
          worst_cov = std::max(worst_cov, (got.cov - want.cov).norm() / want.cov.norm());
        }
      });
  ASSERT_TRUE(rec.ok()) << rec.error().message;
  EXPECT_TRUE(rec->linear());
  EXPECT_EQ(steps, s.network.at_count());
  EXPECT_LT(worst_pose, 1e-9);
  EXPECT_LT(worst_cov, 1e-9);
  const auto st = rec->statistics();
  EXPECT_EQ(st.motions, s.network.frame_count() - 1);
  EXPECT_EQ(st.measurements, s.network.at_count() - st.motions);
  EXPECT_EQ(st.relinearisations, 0);  // linear: never needed
}

TEST(Recursive, LinearEqualsBatchAfterEveryStep2d) { equals_batch_after_every_step<Pose2>(); }
TEST(Recursive, LinearEqualsBatchAfterEveryStep3d) { equals_batch_after_every_step<Pose3>(); }

// With angular error: after the final re-linearisation the recursive estimator sits at the batch
// optimum (χ², poses and the relations' covariances).
template <class Pose>
void reaches_batch_optimum(double threshold, int interval = 50) {
  const auto s = synthetic<Pose>(150, 50, /*angular_error=*/true, 7);
  RecursiveOptions o;
  o.relinearise_threshold = threshold;
  o.relinearise_interval = interval;
  auto rec = replay(s.network, o);
  ASSERT_TRUE(rec.ok()) << rec.error().message;
  EXPECT_FALSE(rec->linear());
  auto it = rec->relinearise();
  ASSERT_TRUE(it.ok()) << it.error().message;
  // The batch optimum converged past the default stopping rule (relative χ² change 1e-7), so
  // that poses can be compared to 1e-6.
  EstimateOptions tight;
  tight.relative_chi2_tolerance = 1e-13;
  auto batch = estimate(rec->network(), tight);
  ASSERT_TRUE(batch.ok());
  const double c_rec = rec->chi2(), c_batch = batch->chi2_final;
  EXPECT_NEAR(c_rec, c_batch, 1e-6 * c_batch);
  EXPECT_NEAR(c_batch, chi2(rec->network(), rec->poses()), 1e-6 * c_batch);
  for (FrameId f = 0; f < rec->network().frame_count(); ++f)
    EXPECT_LT(pose_gap(rec->pose(f), batch->poses[f]), 1e-6) << f;
  auto m = Marginals<Pose>::compute(rec->network(), batch.value());
  ASSERT_TRUE(m.ok());
  for (FrameId b : {FrameId(40), FrameId(149)}) {
    const auto want = m->relative(3, b).value();
    const auto got = rec->relative(3, b).value();
    EXPECT_LT((got.cov - want.cov).norm(), 1e-6 * want.cov.norm()) << b;
  }
  std::cout << "recursive (threshold " << threshold << "): " << rec->statistics().relinearisations
            << " re-linearisations on the way, " << it.value() << " at the end; χ² " << c_rec
            << " (batch " << c_batch << ")\n";
}

TEST(Recursive, ReachesBatchOptimum2d) { reaches_batch_optimum<Pose2>(0.1); }
TEST(Recursive, ReachesBatchOptimum3d) { reaches_batch_optimum<Pose3>(0.1); }
TEST(Recursive, IteratedFilterReachesBatchOptimum) { reaches_batch_optimum<Pose2>(0.0, 1); }

TEST(Recursive, RealLogReachesBatchChi2) {
  if (test::shared_data_dir().empty()) GTEST_SKIP() << "../shared/data not found: skipping";
  const std::string file = test::shared_file("2d/intel.g2o");
  if (file.empty()) return;
  auto any = io::read_network(file);
  ASSERT_TRUE(any.ok());
  const auto& net = std::get<io::Loaded<Pose2>>(any.value()).network;
  auto rec = replay(net);
  ASSERT_TRUE(rec.ok()) << rec.error().message;
  ASSERT_TRUE(rec->relinearise().ok());
  auto batch = estimate(net);
  ASSERT_TRUE(batch.ok());
  EXPECT_NEAR(rec->chi2(), batch->chi2_final, 1e-6 * batch->chi2_final);
}

// sphere2500 as its file lists it (every loop closure after all the odometry), replayed as fast
// as the steps go with its refactorisations built aside (its factor is past the size): the loop
// closures move the map faster than builds end, and the steps that outrun a build drop it and
// re-linearise themselves (RecursiveOptions::aside_step_limit). The online estimate stays near
// the one of the same log refactored in the steps (a second replay; without the limit it was
// 300–3,500 times that), and the final re-linearisation reaches the batch optimum.
TEST(Recursive, ARealLogsClosuresArrivingFasterThanBuildsAsideStayNearTheOptimum) {
  if (test::shared_data_dir().empty()) GTEST_SKIP() << "../shared/data not found: skipping";
  const std::string file = test::shared_file("3d/sphere2500.g2o");
  if (file.empty()) GTEST_SKIP() << "3d/sphere2500.g2o not in ../shared/data: skipping";
  auto any = io::read_network(file);
  ASSERT_TRUE(any.ok());
  const auto& net = std::get<io::Loaded<Pose3>>(any.value()).network;
  RecursiveOptions aside;
  aside.threads = 2;
  aside.refactor_aside_nonzeros = 0;
  RecursiveOptions in_steps = aside;
  in_steps.refactor_aside_nonzeros = -1;
  auto rec = replay(net, aside);
  ASSERT_TRUE(rec.ok()) << rec.error().message;
  auto reference = replay(net, in_steps);
  ASSERT_TRUE(reference.ok()) << reference.error().message;
  EXPECT_LT(rec->chi2(), 1.5 * reference->chi2());
  EXPECT_GT(rec->statistics().asides_dropped, 0);
  ASSERT_TRUE(rec->relinearise().ok());
  auto batch = estimate(net);
  ASSERT_TRUE(batch.ok());
  EXPECT_NEAR(rec->chi2(), batch->chi2_final, 1e-6 * batch->chi2_final);
}

// A final re-linearisation cut short by its iteration limit is not an optimum, and the estimate
// says so (reason, warning) until one converges. Checked against the batch optimum: the map
// left one iteration from a start that was never re-linearised is measurably above it.
TEST(Recursive, ARelinearisationStoppedAtItsLimitSaysSo) {
  const auto s = synthetic<Pose2>(150, 50, /*angular_error=*/true, 7);
  RecursiveOptions o;
  o.relinearise_threshold = 1e9;  // never re-linearised on the way: far from the optimum
  auto rec = replay(s.network, o);
  ASSERT_TRUE(rec.ok()) << rec.error().message;
  EXPECT_EQ(rec->estimate().reason, StopReason::kConverged);  // (nothing asked yet)
  EstimateOptions tight;
  tight.relative_chi2_tolerance = 1e-13;
  auto batch = estimate(rec->network(), tight);
  ASSERT_TRUE(batch.ok());
  auto one = rec->relinearise(1);
  ASSERT_TRUE(one.ok()) << one.error().message;
  EXPECT_EQ(*one, 1);
  ASSERT_GT(rec->chi2(), batch->chi2_final * (1 + 1e-6));  // really not at the optimum
  const Estimate<Pose2> cut = rec->estimate();
  EXPECT_EQ(cut.reason, StopReason::kIterationLimit);
  EXPECT_EQ(cut.iterations, 1);
  const auto w = solution_warnings(rec->network(), cut);
  ASSERT_FALSE(w.empty());
  EXPECT_NE(w.front().find("iteration limit"), std::string::npos) << w.front();
  auto rest = rec->relinearise();
  ASSERT_TRUE(rest.ok()) << rest.error().message;
  EXPECT_LT(*rest, 50);
  EXPECT_NEAR(rec->chi2(), batch->chi2_final, 1e-9 * batch->chi2_final);
  EXPECT_EQ(rec->estimate().reason, StopReason::kConverged);
  for (const auto& m : solution_warnings(rec->network(), rec->estimate()))
    EXPECT_EQ(m.find("iteration limit"), std::string::npos) << m;
}

// A robot's log: the Manhattan world, loop closures to revisited places, 1.7° per step.
auto robots_log() {
  ManhattanOptions mo;
  mo.poses = 1500;
  mo.seed = 2;
  mo.sigma = {0.05, 0.05, 0.03};
  return manhattan_world(mo);
}

// The online estimate (before the final re-linearisation) stays near the optimum because the
// filter re-linearises as frames move (killed the mutant "never re-linearises", which kept the
// first linearisation point and passed every final-optimum test).
TEST(Recursive, OnlineEstimateStaysNearTheOptimumByRelinearising) {
  const auto w = robots_log();
  ASSERT_TRUE(w.ok());
  auto rec = replay(w->network);
  ASSERT_TRUE(rec.ok()) << rec.error().message;
  auto batch = estimate(w->network);
  ASSERT_TRUE(batch.ok());
  RecursiveOptions never;
  never.relinearise_threshold = 1e12;
  auto stale = replay(w->network, never);
  ASSERT_TRUE(stale.ok());
  EXPECT_GT(rec->statistics().relinearisations, 0);
  EXPECT_EQ(stale->statistics().relinearisations, 0);
  const double online = rec->chi2();
  std::printf("[ info ] online χ² %.6g (never re-linearised: %.6g), batch optimum %.6g, %d "
              "re-linearisations\n",
              online, stale->chi2(), batch->chi2_final, rec->statistics().relinearisations);
  EXPECT_LT(online, 0.25 * stale->chi2());
  EXPECT_GE(online, batch->chi2_final * (1 - 1e-9));  // an optimum is an optimum
  // With re-linearisation every 10 ATs the online answer is within 2x of the optimum.
  RecursiveOptions often;
  often.relinearise_interval = 10;
  auto close = replay(w->network, often);
  ASSERT_TRUE(close.ok());
  EXPECT_LT(close->chi2(), 2.0 * batch->chi2_final);
}

// The same world looked at after every AT on one thread: some re-linearisations move only the
// frames that strayed and recompute the part of the factor above their terms (the rest, in
// its order). The online answer ends within 0.1% of the batch optimum (a mix of linearisation
// points that did not match the factor's terms would not), and the final re-linearisation
// reaches it.
TEST(Recursive, ReLinearisingPartOfTheMapKeepsTheOnlineEstimateNearTheOptimum) {
  const auto w = robots_log();
  ASSERT_TRUE(w.ok());
  RecursiveOptions o;
  o.relinearise_interval = 1;
  o.threads = 1;
  auto rec = replay(w->network, o);
  ASSERT_TRUE(rec.ok()) << rec.error().message;
  auto batch = estimate(w->network);
  ASSERT_TRUE(batch.ok());
  const RecursiveStatistics st = rec->statistics();
  std::printf("[ info ] %d re-linearisations, %d of part of the map; online χ² %.6g, optimum %.6g\n",
              st.relinearisations, st.partial_relinearisations, rec->chi2(), batch->chi2_final);
  EXPECT_GT(st.partial_relinearisations, 0);
  EXPECT_LT(st.partial_relinearisations, st.relinearisations);
  EXPECT_LT(rec->chi2(), 1.001 * batch->chi2_final);
  EXPECT_GE(rec->chi2(), batch->chi2_final * (1 - 1e-9));
  ASSERT_TRUE(rec->relinearise().ok());
  EXPECT_NEAR(rec->chi2(), batch->chi2_final, 1e-6 * batch->chi2_final);
}

// A loop closure that pulls the map is not left to the next look: with the looks 1,000 ATs
// apart, the closing AT itself re-linearises (its frames' step is past three times the
// threshold), and the online answer is then within 1% of the batch optimum of the same ATs
// (measured: 0.11%). One Gauss-Newton step from the dead-reckoned map (the answer without that
// re-linearisation, from a second map that never re-linearises) is 30 times the optimum.
TEST(Recursive, AClosurePullingTheMapReLinearisesAtOnce) {
  RecursiveOptions o;
  o.relinearise_interval = 1000;
  o.threads = 1;
  RecursiveOptions never = o;  // the same map, never re-linearised: one Gauss-Newton step
  never.relinearise_threshold = 1e9;
  RecursiveEstimator<Pose2> r(o), one_step(never);
  ASSERT_TRUE(r.start("0").ok());
  ASSERT_TRUE(one_step.start("0").ok());
  const int n = 40;
  const double turn = 2 * M_PI / n;
  // Odometry that turns 10% too little: dead reckoning ends far from the start.
  const AT2 odo{Pose2(1, 0, 0.9 * turn), Eigen::Vector3d(0.01, 0.01, 0.0004).asDiagonal()};
  for (int k = 1; k < n; ++k) {
    auto rep = r.add("o" + std::to_string(k), std::to_string(k - 1), std::to_string(k), odo);
    ASSERT_TRUE(rep.ok()) << rep.error().message;
    EXPECT_EQ(rep->relinearisations, 0) << "odometry alone moves nothing";
    ASSERT_TRUE(one_step.add("o" + std::to_string(k), std::to_string(k - 1), std::to_string(k), odo).ok());
  }
  // The true relation of the last frame to the first: n − 1 true steps of the polygon.
  Pose2 last;
  for (int k = 1; k < n; ++k) last = compose(last, Pose2(1, 0, turn));
  const AT2 closure{inverse(last), Eigen::Vector3d(0.01, 0.01, 0.0004).asDiagonal()};
  auto rep = r.add("c", std::to_string(n - 1), "0", closure);
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  ASSERT_TRUE(one_step.add("c", std::to_string(n - 1), "0", closure).ok());
  auto batch = estimate(r.network());
  ASSERT_TRUE(batch.ok());
  std::printf("[ info ] the closure: %d re-linearisation(s); online χ² %.6g, one step %.6g, "
              "optimum %.6g\n", rep->relinearisations, r.chi2(), one_step.chi2(), batch->chi2_final);
  EXPECT_GT(one_step.chi2(), 2 * batch->chi2_final);
  EXPECT_EQ(rep->relinearisations, 1);
  EXPECT_LT(r.chi2(), 1.01 * batch->chi2_final);
  EXPECT_GE(r.chi2(), batch->chi2_final * (1 - 1e-9));
}

// A log with sensings in the native format: the reader keeps their kind and place, replay gates
// them. The gate's d² is checked against the innovation computed here from the map's own
// prediction relative(r2, lm), and the threshold against the χ² quantile.
TEST(Recursive, ReplayGatesTheLogsSensings) {
  const std::string text =
      "fov r2 1.2 10\n"
      "at A w r1 1 0 0.1 sigma 0.05 0.05 0.02\n"
      "at B r1 r2 1 0 0.1 sigma 0.05 0.05 0.02\n"
      "at L w lm 3 1 0 sigma 0.1 0.1 0.05\n"
      "sense S1 r2 lm 1.07 0.4 -0.2 sigma 0.05 0.05 0.02\n"
      "sense S2 r2 lm 1.05 0.43 -0.21 sigma 0.05 0.05 0.02\n"
      "at C r2 r3 1 0 0 sigma 0.05 0.05 0.02\n"
      "sense WRONG r3 lm 2.5 -3 1 sigma 0.05 0.05 0.02\n"
      "sense_polar P r3 lm 0.49 1.08 sigma 0.05 0.05\n";
  auto r = io::parse_network(text, "s.atn");
  ASSERT_TRUE(r.ok()) << r.error().message;
  const auto& net = std::get<io::Loaded<Pose2>>(r.value()).network;
  ASSERT_EQ(net.at_count(), 7);
  EXPECT_EQ(net.at(3).kind, AtKind::kSensing);
  EXPECT_EQ(net.at(2).kind, AtKind::kAt);
  ASSERT_EQ(net.polar_sensings().size(), 1u);
  EXPECT_EQ(net.polar_sensings()[0].after_ats, 7);
  EXPECT_EQ(net.polar_sensings()[0].line, 9);
  ASSERT_TRUE(net.frame(*net.find_frame("r2")).field_of_view.has_value());
  // The native writer keeps them (and reads back the same).
  auto written = io::write_network(net, io::Format::kNative);
  ASSERT_TRUE(written.ok());
  auto back = io::parse_network(written.value(), "back.atn");
  ASSERT_TRUE(back.ok()) << back.error().message << "\n" << written.value();
  const auto& nb = std::get<io::Loaded<Pose2>>(back.value()).network;
  EXPECT_EQ(nb.at(4).kind, AtKind::kSensing);
  EXPECT_EQ(nb.polar_sensings().size(), 1u);
  EXPECT_EQ(nb.polar_sensings()[0].after_ats, 7);

  // The map just before the sensings, to predict them independently.
  Network2 before;
  for (const char* f : {"w", "r1", "r2", "lm"}) before.frame_id(f);
  for (int k = 0; k < 3; ++k) before.add_at(net.at(k).name, net.at(k).from, net.at(k).to, net.at(k).at).value();
  auto pre = replay(before);
  ASSERT_TRUE(pre.ok());
  const auto pred = pre->relative(*pre->network().find_frame("r2"), *pre->network().find_frame("lm")).value();
  const AT2 z = merge(net.at(3).at, net.at(4).at).value();  // S1 ⊗ S2
  const Eigen::Vector3d v = minus(z.mean, pred.mean);
  const double d2 = v.dot((pred.cov + z.cov).ldlt().solve(v));

  ReplayReport report;
  auto rec = replay(net, {}, {}, &report);
  ASSERT_TRUE(rec.ok()) << rec.error().message;
  ASSERT_EQ(report.sensings.size(), 3u);
  const auto& s12 = report.sensings[0];
  EXPECT_EQ(s12.name, "S1+1");
  EXPECT_EQ(s12.merged, 2);
  EXPECT_TRUE(s12.applied);
  EXPECT_NEAR(s12.distance_squared, d2, 1e-9 * std::max(1.0, d2));
  EXPECT_NEAR(s12.threshold, chi2_quantile(0.99, 3), 1e-12);
  ASSERT_TRUE(s12.feasibility.has_value());  // r2 has a field of view
  const auto& wrong = report.sensings[1];
  EXPECT_EQ(wrong.name, "WRONG");
  EXPECT_FALSE(wrong.applied);
  EXPECT_GT(wrong.distance_squared, wrong.threshold);
  EXPECT_FALSE(wrong.feasibility.has_value());  // r3 has none
  EXPECT_TRUE(report.sensings[2].polar);
  // The rejected sensing left the map as it was: the same as a log without it.
  std::string without = text;
  without.erase(without.find("sense WRONG"), without.find("sense_polar") - without.find("sense WRONG"));
  auto r2 = io::parse_network(without, "w.atn");
  ReplayReport report2;
  auto rec2 = replay(std::get<io::Loaded<Pose2>>(r2.value()).network, {}, {}, &report2);
  ASSERT_TRUE(rec2.ok());
  const auto p1 = rec->poses(), p2 = rec2->poses();
  ASSERT_EQ(p1.size(), p2.size());
  for (std::size_t f = 0; f < p1.size(); ++f) EXPECT_LT(minus(p1[f], p2[f]).norm(), 1e-12);
  // The polar sensing P (r3 → lm, range and bearing) against its gate computed here: the map's
  // prediction just before it (the log without P; WRONG was rejected, so without it too),
  // mapped to range and bearing by their closed forms with a central-difference Jacobian.
  auto polar_gate = [&](const std::string& log, double range, double bearing, const SensingOutcome& got) {
    auto before_p = io::parse_network(log.substr(0, log.find("sense_polar")), "p.atn");
    ASSERT_TRUE(before_p.ok());
    auto map = replay(std::get<io::Loaded<Pose2>>(before_p.value()).network);
    ASSERT_TRUE(map.ok());
    const auto& mn = map->network();
    const AT2 rel = map->relative(*mn.find_frame("r3"), *mn.find_frame("lm")).value();
    auto polar = [](const Eigen::Vector2d& t) { return Eigen::Vector2d(t.norm(), std::atan2(t.y(), t.x())); };
    const Eigen::Vector2d t(rel.mean.x, rel.mean.y), h = polar(t);
    Eigen::Matrix2d H;
    for (int c = 0; c < 2; ++c) {
      Eigen::Vector2d e = Eigen::Vector2d::Zero();
      e(c) = 1e-6;
      H.col(c) = (polar(t + e) - polar(t - e)) / 2e-6;
    }
    const Eigen::Matrix2d S = H * rel.cov.topLeftCorner<2, 2>() * H.transpose() +
                              Eigen::Vector2d(0.05 * 0.05, 0.05 * 0.05).asDiagonal().toDenseMatrix();
    const Eigen::Vector2d v(range - h(0), wrap_angle(bearing - h(1)));
    const double d2 = v.dot(S.ldlt().solve(v));
    EXPECT_TRUE(got.polar);
    EXPECT_NEAR(got.distance_squared, d2, 1e-6 * std::max(1.0, d2));
    EXPECT_NEAR(got.threshold, chi2_quantile(0.99, 2), 1e-12);
    EXPECT_EQ(got.applied, d2 <= got.threshold) << d2;
  };
  polar_gate(without, 0.49, 1.08, report.sensings[2]);
  EXPECT_TRUE(report.sensings[2].applied) << "P agrees with the map";
  // A range 0.4 m short: rejected by the same gate.
  std::string short_range = without;
  short_range.replace(short_range.find("lm 0.49 1.08"), 12, "lm 0.09 1.08");
  auto rs = io::parse_network(short_range, "s.atn");
  ASSERT_TRUE(rs.ok());
  ReplayReport report_short;
  ASSERT_TRUE(replay(std::get<io::Loaded<Pose2>>(rs.value()).network, {}, {}, &report_short).ok());
  ASSERT_EQ(report_short.sensings.size(), 2u);
  polar_gate(short_range, 0.09, 1.08, report_short.sensings[1]);
  EXPECT_FALSE(report_short.sensings[1].applied);
  // A tighter gate rejects the merged pair too; a gate outside (0, 1) is an error.
  RecursiveOptions strict;
  strict.gate_probability = 1e-6;
  ReplayReport report3;
  ASSERT_TRUE(replay(net, strict, {}, &report3).ok());
  EXPECT_FALSE(report3.sensings[0].applied);
  strict.gate_probability = 1.0;
  EXPECT_FALSE(replay(net, strict).ok());
}

TEST(Recursive, SensingRecordsWithBadInputNameTheirLine) {
  auto err = [](const std::string& text) {
    auto r = io::parse_network(text, "b.atn");
    return r.ok() ? std::string("(no error)") : r.error().message;
  };
  EXPECT_NE(err("at A a b 1 0 0 sigma 1 1 1\nsense S a b 1 0 0 cov 1 0 0 -1 0 1\n")
                .find("b.atn:2: covariance is not positive semi-definite"),
            std::string::npos);
  EXPECT_NE(err("at A a b 1 0 0 sigma 1 1 1\nsense_polar P a c 2 0.1 sigma 0.1 0.1\n")
                .find("b.atn:2: sense_polar 'P': frame 'c' is in no AT or frame record"),
            std::string::npos);
  EXPECT_NE(err("at A a b 1 0 0 sigma 1 1 1\nsense_polar P a b -2 0.1 sigma 0.1 0.1\n")
                .find("b.atn:2: range '-2' is not positive"),
            std::string::npos);
  EXPECT_NE(err("at A a b 1 0 0 sigma 1 1 1\nfov b 2.5 10\n").find("b.atn:2:"), std::string::npos);
  EXPECT_NE(err("at A a b 1 0 0 sigma 1 1 1\nfov z 1 10\n").find("b.atn:2: fov: no frame named 'z'"),
            std::string::npos);
}

TEST(Recursive, BadInputIsAnErrorAndLeavesTheMapUnchanged) {
  RecursiveEstimator<Pose2> r;
  const AT2 odo{Pose2(1, 0, 0.1), Eigen::Vector3d(0.01, 0.01, 0.001).asDiagonal()};
  EXPECT_FALSE(r.add("a", "0", "1", odo).ok());  // not started
  ASSERT_TRUE(r.start("0").ok());
  EXPECT_FALSE(r.start("again").ok());
  ASSERT_TRUE(r.add("a", "0", "1", odo).ok());
  const auto before = r.poses();
  auto unknown = r.add("b", "7", "8", odo);
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.error().message.find("not in the map"), std::string::npos);
  AT2 bad = odo;
  bad.cov(0, 1) = 0.5;  // not symmetric
  EXPECT_FALSE(r.add("c", "1", "2", bad).ok());
  bad = odo;
  bad.cov(0, 0) = std::nan("");
  EXPECT_FALSE(r.add("c", "1", "2", bad).ok());
  AT2 exact = odo;
  exact.cov.row(2).setZero();
  exact.cov.col(2).setZero();
  auto mixed = r.add("d", "1", "2", exact);
  ASSERT_FALSE(mixed.ok());
  EXPECT_NE(mixed.error().message.find("exactly known rotation"), std::string::npos);
  EXPECT_FALSE(r.add("e", "1", "1", odo).ok());
  AT2 nan_mean = odo;
  nan_mean.mean = Pose2(std::nan(""), 0, 0);
  EXPECT_FALSE(r.add("f", "1", "2", nan_mean).ok());
  EXPECT_FALSE(r.sense(0, 1, std::span<const AT2>(&nan_mean, 1), 0.9).ok());
  EXPECT_FALSE(r.sense(0, 1, std::span<const AT2>(&odo, 1), 1.0).ok());  // gate probability
  EXPECT_FALSE(r.sense(0, 1, std::span<const AT2>(), 0.9).ok());         // nothing to merge
  EXPECT_FALSE(r.plan(0, 1, bad.cov, 0, 1).ok());                        // NaN covariance
  EXPECT_FALSE(r.plan(0, 0, odo.cov, 0, 1).ok());
  EXPECT_EQ(r.network().at_count(), 1);
  EXPECT_EQ(r.network().frame_count(), 2);
  const auto after = r.poses();
  for (std::size_t f = 0; f < before.size(); ++f) EXPECT_EQ(before[f].vector(), after[f].vector());
  EXPECT_FALSE(r.relative(0, 5).ok());
}

// Found by fuzz_recursive (this session's campaign, after 1.5 million inputs): a loop closure
// contradicting its motions by two thousand kilometres is applied, the re-linearisation at the
// exploded estimate fails (a singular information matrix), and the refused AT left the map's
// poses moved by 1e7 m. A failing step now puts the map back: frames, ATs, linearisation point
// and factor as before, and the next AT goes in as if the bad one had never come.
// A fuzzing finding: this log's last AT closes a loop through a frame 2,000 km out on a heading
// known to 2.7° (position variances of 5e9 m² beside 2e-3 rad²). It once broke the L D Lᵀ
// factor's update (a negative pivot) and was refused; the orthogonal updates take it, and then
// Gauss-Newton from the motions' poses need not converge (a dense QR Gauss-Newton on the same
// terms does not either). Whatever the steps do, the map stays consistent: each AT is taken or
// refused with the map as it was, the χ² the map reports is the one of its poses (recomputed
// here from the ATs), and every answer is finite or an Error. (Refused steps are tested by
// injecting the failure, below.)
TEST(Recursive, AWildlyInconsistentLoopLeavesAConsistentMap) {
  const std::string log =
      "angles degrees\n"
      "at B w v  3.78 -2074 -8   cov 0.030 0.004 0.0002  0.015 0.0001  0.0012\n"
      "at C t v  1.2 -1.8 -35   cov 0.008 0.001 0.0000  0.006 0.0001  0.0004\n"
      "at D t u  0.5 -2E6 -60   cov 0.012 0.003 0.0001  0.010 0.0000  0.0006\n"
      "at E u v -0.30  1.05  32   cov 0.009 0.000 0.0001  0.010 0.0002  0.0005\n";
  auto l = io::parse_network<Pose2>(log, "found.atn");
  ASSERT_TRUE(l.ok()) << l.error().message;
  const auto& net = l->network;
  RecursiveOptions o;
  o.relinearise_interval = 3;
  o.relinearise_threshold = 0.05;
  RecursiveEstimator<Pose2> map(o);
  ASSERT_TRUE(map.start("w").ok());
  auto consistent = [&](const char* when) {
    const Network<Pose2>& n = map.network();
    const std::vector<Pose2> x = map.poses();
    double chi2 = 0.0;
    for (AtId k = 0; k < n.at_count(); ++k) {
      const auto& e = n.at(k);
      const Eigen::Vector3d err = measurement_error(e.at.mean, x[e.from], x[e.to]);
      // (the AT's covariance is the paper's, about the parent frame; g2o's error is local)
      auto W = information_from_covariance(e.at.mean, e.at.cov, NoiseModel::kG2oLocal);
      ASSERT_TRUE(W.ok());
      chi2 += err.dot(*W * err);
    }
    EXPECT_NEAR(map.chi2(), chi2, 1e-9 * (1 + chi2)) << when;
    for (FrameId f = 1; f < n.frame_count(); ++f) {
      auto r = map.relative(0, f);
      if (r.ok()) EXPECT_TRUE(r->cov.allFinite() && r->mean.vector().allFinite()) << when << f;
    }
  };
  for (AtId k = 0; k < net.at_count(); ++k) {
    const auto& e = net.at(k);
    const int frames = map.network().frame_count(), ats = map.network().at_count();
    auto r = map.add(e.name, net.frame(e.from).name, net.frame(e.to).name, e.at, e.file_noise);
    if (!r.ok()) {
      EXPECT_NE(r.error().message.find("the map is as it was"), std::string::npos)
          << r.error().message;
      EXPECT_EQ(map.network().frame_count(), frames);
      EXPECT_EQ(map.network().at_count(), ats);
    }
    consistent("after an AT");
  }
  (void)map.relinearise(50, 1e-12);
  consistent("after re-linearising");
}

// A failure inside the factor's modifications, re-linearisations or reorderings (injected through
// IncrementalCholesky's test seam after the operation has changed the factor, as a failure
// midway would) at every step of a log with loops, 2-D and 3-D, with angular error and
// without: the step is refused and says so, the map is as it was (the frames, ATs, poses and χ²
// of a twin that stopped before the step), and adding the same AT again then carries on to the
// answer of a map that never failed.
template <class Pose>
void injected_failures_leave_the_map(bool angular_error, const RecursiveOptions& o) {
  const auto s = synthetic<Pose>(14, 6, angular_error);
  const auto& net = s.network;
  auto add = [&](RecursiveEstimator<Pose>& m, AtId k) {
    const auto& e = net.at(k);
    return m.add(e.name, net.frame(e.from).name, net.frame(e.to).name, e.at, e.file_noise);
  };
  auto fresh = [&](AtId steps) {
    RecursiveEstimator<Pose> m(o);
    EXPECT_TRUE(m.start(net.frame(0).name).ok());
    for (AtId k = 0; k < steps; ++k) EXPECT_TRUE(add(m, k).ok()) << k;
    return m;
  };
  auto same_map = [&](const RecursiveEstimator<Pose>& a, const RecursiveEstimator<Pose>& b,
                      const std::string& where) {
    ASSERT_EQ(a.network().frame_count(), b.network().frame_count()) << where;
    ASSERT_EQ(a.network().at_count(), b.network().at_count()) << where;
    const auto pa = a.poses(), pb = b.poses();
    for (std::size_t f = 0; f < pa.size(); ++f)
      EXPECT_LT(pose_gap(pa[f], pb[f]), 1e-9) << where << ", frame " << f;
    EXPECT_NEAR(a.chi2(), b.chi2(), 1e-9 * (1.0 + b.chi2())) << where;
  };
  const RecursiveEstimator<Pose> clean = fresh(net.at_count());
  int injected = 0;
  for (AtId k = 0; k < net.at_count(); ++k) {
    for (int calls = 0;; ++calls) {
      RecursiveEstimator<Pose> map = fresh(k);
      const RecursiveEstimator<Pose> twin = fresh(k);
      IncrementalCholesky::fail_after_for_testing(calls);
      auto r = add(map, k);
      IncrementalCholesky::fail_after_for_testing(-1);
      if (r.ok()) break;  // the step made no more than `calls` calls: the next AT
      ++injected;
      const std::string where = "AT " + std::to_string(k) + ", call " + std::to_string(calls);
      EXPECT_NE(r.error().message.find("injected failure"), std::string::npos) << where << ": " << r.error().message;
      EXPECT_NE(r.error().message.find("the map is as it was"), std::string::npos) << where;
      same_map(map, twin, where);
      for (AtId j = k; j < net.at_count(); ++j) ASSERT_TRUE(add(map, j).ok()) << where;
      same_map(map, clean, where + ", then to the end");
    }
  }
  EXPECT_GT(injected, net.at_count());  // every step has at least one call to fail
}

TEST(Recursive, InjectedFactorFailuresLeaveTheMapAsItWas2d) {
  injected_failures_leave_the_map<Pose2>(true, RecursiveOptions{});
}
TEST(Recursive, InjectedFactorFailuresLeaveTheMapAsItWas3d) {
  injected_failures_leave_the_map<Pose3>(true, RecursiveOptions{});
}
TEST(Recursive, InjectedFactorFailuresLeaveTheMapAsItWasWithoutAngularError) {
  injected_failures_leave_the_map<Pose2>(false, RecursiveOptions{});
}
TEST(Recursive, InjectedFailuresInReLinearisationsLeaveTheMapAsItWas) {
  RecursiveOptions o;  // re-linearise after every AT: failures inside the refactorisations
  o.relinearise_threshold = 0.0;
  o.relinearise_interval = 1;
  injected_failures_leave_the_map<Pose2>(true, o);
}

// A polar sensing that fails inside the factor's update leaves the map as it was too.
TEST(Recursive, AnInjectedFailureInAPolarUpdateLeavesTheMapAsItWas) {
  const auto s = synthetic<Pose2>(8, 2, true);
  const auto& net = s.network;
  auto run = [&]() {
    RecursiveEstimator<Pose2> m;
    EXPECT_TRUE(m.start(net.frame(0).name).ok());
    for (AtId k = 0; k < net.at_count(); ++k) {
      const auto& e = net.at(k);
      EXPECT_TRUE(m.add(e.name, net.frame(e.from).name, net.frame(e.to).name, e.at).ok());
    }
    return m;
  };
  RecursiveEstimator<Pose2> map = run();
  const RecursiveEstimator<Pose2> twin = run();
  const auto rel = map.relative(0, 5);
  ASSERT_TRUE(rel.ok());
  Eigen::MatrixXd H;
  const Eigen::VectorXd z = polar_of(Eigen::VectorXd(rel->mean.translation()), &H);
  const PolarSensing sensing{z, Eigen::Vector2d(0.01, 1e-4).asDiagonal()};
  int injected = 0;
  for (int calls = 0;; ++calls) {
    IncrementalCholesky::fail_after_for_testing(calls);
    auto r = map.add_polar(0, 5, sensing);
    IncrementalCholesky::fail_after_for_testing(-1);
    if (r.ok()) break;
    ++injected;
    EXPECT_NE(r.error().message.find("injected failure"), std::string::npos) << r.error().message;
    EXPECT_NE(r.error().message.find("the map is as it was"), std::string::npos);
    const auto a = map.poses(), b = twin.poses();
    for (std::size_t f = 0; f < a.size(); ++f) EXPECT_LT(pose_gap(a[f], b[f]), 1e-9) << f;
    EXPECT_NEAR(map.chi2(), twin.chi2(), 1e-9 * (1.0 + twin.chi2()));
    EXPECT_EQ(map.statistics().measurements, twin.statistics().measurements);
  }
  EXPECT_GE(injected, 1);
  EXPECT_EQ(map.statistics().measurements, twin.statistics().measurements + 1);  // then applied
}

// Found by fuzz_recursive: a map with only its reference (every AT refused so far) has no factor
// yet; every query must still answer (the reference's own pose, a zero relation).
TEST(Recursive, AMapWithOnlyItsReferenceAnswers) {
  RecursiveEstimator<Pose2> r;
  ASSERT_TRUE(r.start("base", Pose2(1, 2, 0.3)).ok());
  const auto poses = r.poses();
  ASSERT_EQ(poses.size(), 1u);
  EXPECT_EQ(poses[0].vector(), Pose2(1, 2, 0.3).vector());
  EXPECT_EQ(r.pose(0).vector(), Pose2(1, 2, 0.3).vector());
  auto self = r.relative(0, 0);
  ASSERT_TRUE(self.ok()) << self.error().message;
  EXPECT_LT(self->mean.vector().norm(), 1e-15);
  EXPECT_EQ(self->cov.norm(), 0.0);
  EXPECT_EQ(r.chi2(), 0.0);
  EXPECT_TRUE(r.relinearise().ok());
  EXPECT_EQ(r.estimate().poses.size(), 1u);
  // Refused ATs leave it so, and a later motion works.
  AT2 bad{Pose2(1, 0, 0), Eigen::Matrix3d::Identity()};
  bad.cov(0, 1) = 0.5;
  EXPECT_FALSE(r.add("b", "base", "x", bad).ok());
  EXPECT_EQ(r.poses().size(), 1u);
  ASSERT_TRUE(r.add("odo", "base", "x", AT2{Pose2(1, 0, 0), 0.01 * Eigen::Matrix3d::Identity()}).ok());
  EXPECT_NEAR(r.pose(1).x, 1 + std::cos(0.3), 1e-12);
}

TEST(Recursive, ReplayNamesTheLineOfABadOrder) {
  Network2 n;
  const FrameId a = n.add_frame("a").value(), b = n.add_frame("b").value(),
                c = n.add_frame("c").value(), d = n.add_frame("d").value();
  const AT2 odo{Pose2(1, 0, 0), Eigen::Matrix3d::Identity() * 0.01};
  n.add_at("ab", a, b, odo, {}, 3).value();
  n.add_at("cd", c, d, odo, {}, 4).value();
  auto r = replay(n);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("line 4"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("not connected"), std::string::npos) << r.error().message;
}

// ATs logged out of reach wait until one of their frames is in the map; the result is the same.
TEST(Recursive, ReplayDefersATsUntilReached) {
  const auto s = synthetic<Pose2>(40, 10, /*angular_error=*/false, 2);
  Network2 reversed;
  for (const auto& f : s.network.frames()) reversed.add_frame(f.name, f.initial).value();
  for (AtId k = s.network.at_count() - 1; k >= 0; --k) {
    const auto& e = s.network.at(k);
    reversed.add_at(e.name, e.from, e.to, e.at).value();
  }
  std::vector<AtId> seen;
  auto r = replay<Pose2>(reversed, {},
                         [&](AtId k, const StepReport&, const auto&) { seen.push_back(k); });
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(static_cast<int>(seen.size()), reversed.at_count());
  std::sort(seen.begin(), seen.end());
  EXPECT_EQ(std::unique(seen.begin(), seen.end()), seen.end());
  auto batch = estimate(s.network).value();
  for (FrameId f = 0; f < s.network.frame_count(); ++f) {
    const auto mine = r->network().find_frame(s.network.frame(f).name);
    ASSERT_TRUE(mine.has_value());
    EXPECT_LT(pose_gap(r->pose(*mine), batch.poses[f]), 1e-9) << f;
  }
}

}  // namespace
}  // namespace atnet::graph
