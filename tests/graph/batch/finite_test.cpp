// Nothing non-finite leaves the library as an answer: within the readers' bounds
// (network_io.hpp's kMax* constants) every operation gives a finite result or an Error, and past
// them an overflow is an Error naming what overflowed.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>

#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/graph/reduce/reduce.hpp"
#include "atnet/io/network_io.hpp"
#include "support/poses.hpp"

namespace atnet::graph {
namespace {

// Log-uniform in [lo, hi]: the whole accepted range of magnitudes, not only typical ones.
double log_uniform(Rng& rng, double lo, double hi) {
  return std::exp(std::log(lo) + rng.uniform() * (std::log(hi) - std::log(lo)));
}

// A random covariance at the edge of what a file may hold: standard deviations from 1e-9 to
// sqrt(kMaxVariance), correlated.
template <int N>
Eigen::Matrix<double, N, N> extreme_covariance(Rng& rng) {
  Eigen::Matrix<double, N, 1> sigma;
  for (int i = 0; i < N; ++i) sigma(i) = log_uniform(rng, 1e-9, std::sqrt(io::kMaxVariance));
  const auto corr = test::random_covariance<N>(rng, 1.0);
  const Eigen::Matrix<double, N, 1> s =
      sigma.cwiseProduct(corr.diagonal().cwiseSqrt().cwiseInverse());
  Eigen::Matrix<double, N, N> c = s.asDiagonal() * corr * s.asDiagonal();
  return 0.5 * (c + c.transpose());
}

// A random pose with translations up to half of kMaxTranslation (relations between two such
// poses stay near the bound).
template <class Pose>
Pose extreme_pose(Rng& rng) {
  const double t = 0.5 * log_uniform(rng, 1e-3, io::kMaxTranslation);
  if constexpr (Pose::kDof == 3) {
    return Pose2(t * (2 * rng.uniform() - 1), t * (2 * rng.uniform() - 1),
                 M_PI * (2 * rng.uniform() - 1));
  } else {
    Pose3 p = test::random_pose3(rng, 1.0);
    p.t = t * Eigen::Vector3d(2 * rng.uniform() - 1, 2 * rng.uniform() - 1, 2 * rng.uniform() - 1);
    return p;
  }
}

// The AT of `to` relative to `from` as a log holds it: the true relation plus a draw from its
// covariance (loops are consistent), translation standard deviations near `scale` (one log's
// sensors are alike; across trials scale spans 1e-3 to the bound), angular ones 1e-4 to 0.1 rad.
template <class Pose>
ApproxTransform<Pose> measured(Rng& rng, const Pose& from, const Pose& to, double scale) {
  constexpr int N = Pose::kDof;
  constexpr int kT = N == 3 ? 2 : 3;
  Eigen::Matrix<double, N, 1> sigma;
  for (int i = 0; i < N; ++i)
    sigma(i) = i < kT ? scale * (0.5 + 1.5 * rng.uniform()) : log_uniform(rng, 1e-4, 0.1);
  const auto corr = test::random_covariance<N>(rng, 1.0);
  const Eigen::Matrix<double, N, 1> s =
      sigma.cwiseProduct(corr.diagonal().cwiseSqrt().cwiseInverse());
  ApproxTransform<Pose> a;
  a.cov = s.asDiagonal() * corr * s.asDiagonal();
  a.cov = (0.5 * (a.cov + a.cov.transpose())).eval();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, N, N>> es(a.cov);
  Eigen::Matrix<double, N, 1> z;
  for (int i = 0; i < N; ++i) z(i) = rng.normal();
  const Eigen::Matrix<double, N, 1> d =
      es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).cwiseSqrt().cwiseProduct(z);
  a.mean = plus(between(from, to), typename Pose::Tangent(d));
  return a;
}

template <class Pose>
void property_within_bounds() {
  Rng rng(11);
  int merged = 0, reduced = 0, refused = 0;
  constexpr int kTrials = 400;
  for (int trial = 0; trial < kTrials; ++trial) {
    const Pose pw = extreme_pose<Pose>(rng), px = extreme_pose<Pose>(rng),
               py = extreme_pose<Pose>(rng), pu = extreme_pose<Pose>(rng);
    // Compounding and reversal have no error path: within the bounds, with any covariances, they
    // must stay finite.
    ApproxTransform<Pose> e1{pw, extreme_covariance<Pose::kDof>(rng)};
    ApproxTransform<Pose> e2{px, extreme_covariance<Pose::kDof>(rng)};
    ASSERT_TRUE(is_finite(compound(e1, e2))) << "trial " << trial;
    ASSERT_TRUE(is_finite(reverse(e1))) << "trial " << trial;
    ASSERT_TRUE(is_finite(compound(compound(e1, e2), reverse(e1)))) << "trial " << trial;
    const double scale = log_uniform(rng, 1e-3, std::sqrt(io::kMaxVariance));
    const auto a = measured(rng, pw, px, scale), b = measured(rng, px, py, scale),
               c = measured(rng, pw, py, scale);
    // Two measurements of one relation (w → y directly and through x).
    auto m = merge(compound(a, b), c);
    if (m) {
      ASSERT_TRUE(is_finite(m.value())) << "trial " << trial;
      ++merged;
    } else {
      EXPECT_FALSE(m.error().message.empty());
    }
    // The Wheatstone bridge (Fig. 3): series, parallel and Delta-Y on extreme ATs.
    Network<Pose> n;
    const FrameId w = n.frame_id("w"), x = n.frame_id("x"), y = n.frame_id("y"),
                  u = n.frame_id("u");
    ASSERT_TRUE(n.add_at("A", w, x, a).ok());
    ASSERT_TRUE(n.add_at("B", w, y, c).ok());
    ASSERT_TRUE(n.add_at("C", x, y, b).ok());
    ASSERT_TRUE(n.add_at("D", x, u, measured(rng, px, pu, scale)).ok());
    ASSERT_TRUE(n.add_at("E", y, u, measured(rng, py, pu, scale)).ok());
    for (auto [from, to] : {std::pair{w, u}, std::pair{x, y}}) {
      auto r = reduce(n, from, to);
      if (r) {
        ASSERT_TRUE(is_finite(r->at)) << "trial " << trial << ": " << r->expression;
        ++reduced;
      } else {
        EXPECT_FALSE(r.error().message.empty());
        ++refused;
      }
    }
  }
  // Most extreme inputs still have answers: the property is not met by refusing everything.
  EXPECT_GT(merged, kTrials * 9 / 10);
  EXPECT_GT(reduced, 8 * refused);
}

TEST(Finite, OperationsWithinTheReadersBoundsAreFiniteOrAnError2D) {
  property_within_bounds<Pose2>();
}
TEST(Finite, OperationsWithinTheReadersBoundsAreFiniteOrAnError3D) {
  property_within_bounds<Pose3>();
}

TEST(Finite, FiniteOrErrorNamesThePart) {
  AT2 a;
  a.cov(0, 0) = std::numeric_limits<double>::infinity();
  auto r = finite_or_error(a, "compounding A ⊕ D");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().message,
            "the covariance overflows when compounding A ⊕ D (the result is not a finite number)");
  a.mean = Pose2(std::nan(""), 0, 0);
  EXPECT_NE(finite_or_error(a, "x").error().message.find("the mean overflows"), std::string::npos);
  EXPECT_TRUE(finite_or_error(AT2{}, "x").ok());
}

// Past the bounds (a library user can build any network): the overflow is an Error.
TEST(Finite, ReducerOverflowIsAnErrorNamingTheExpression) {
  Network2 n;
  const FrameId w = n.frame_id("w"), x = n.frame_id("x"), y = n.frame_id("y");
  AT2 big;
  big.mean = Pose2(1e200, 1e200, 1.0);
  big.cov = 1e290 * Eigen::Matrix3d::Identity();
  ASSERT_TRUE(n.add_at("A", w, x, big).ok());
  ASSERT_TRUE(n.add_at("B", x, y, big).ok());
  auto r = reduce(n, w, y);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("overflows when compounding A ⊕ B"), std::string::npos)
      << r.error().message;
}

TEST(Finite, MergeOverflowIsAnError) {
  AT2 a, b;
  a.mean = Pose2(1e308, 0, 0);
  b.mean = Pose2(-1e308, 0, 0);
  a.cov = b.cov = 1e300 * Eigen::Matrix3d::Identity();
  auto m = merge(a, b);
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.error().message.find("overflows when merging"), std::string::npos)
      << m.error().message;
}

TEST(Finite, EstimatorWithAnOverflowingStartIsAnErrorNamingTheAt) {
  Network2 n;
  const FrameId a = *n.add_frame("a", Pose2(0, 0, 0));
  const FrameId b = *n.add_frame("b", Pose2(1e300, 0, 0));
  AT2 m;
  m.mean = Pose2(1, 0, 0);
  m.cov = 0.01 * Eigen::Matrix3d::Identity();
  ASSERT_TRUE(n.add_at("odo", a, b, m).ok());
  auto e = estimate(n, {.initialisation = Initialisation::kFile});
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.error().message.find("initial χ² is not finite: the term of AT 'odo'"),
            std::string::npos)
      << e.error().message;
  // The default start passes over the file's overflowing pose: b one metre from a.
  auto by_default = estimate(n);
  ASSERT_TRUE(by_default.ok()) << by_default.error().message;
  EXPECT_EQ(by_default->initialisation, Initialisation::kChordal);
  EXPECT_NEAR(by_default->poses[b].x, 1.0, 1e-9);
}

// Found by fuzz_recursive: an exactly known AT (zero covariance) in a map without angular error
// gave the recursive estimator NaN answers (exit 0 from the command line). Both estimators
// refuse it by name; the reducer answers exactly.
TEST(Finite, AnExactlyKnownTranslationIsRefusedByTheEstimators) {
  Network2 n;
  const FrameId a = n.frame_id("a"), b = n.frame_id("b"), c = n.frame_id("c");
  const AT2 exact{Pose2(1, 0, 0), Eigen::Matrix3d::Zero()};
  ASSERT_TRUE(n.add_at("A", a, b, exact).ok());
  ASSERT_TRUE(n.add_at("B", b, c, exact).ok());
  const std::string why = "AT 'A' (a -> b) has an exactly known (or singular) translation";
  auto e = estimate(n);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.error().message.find(why), std::string::npos) << e.error().message;
  RecursiveEstimator<Pose2> r;
  ASSERT_TRUE(r.start("a").ok());
  auto s = r.add("A", "a", "b", exact);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message.find(why), std::string::npos) << s.error().message;
  EXPECT_EQ(r.network().frame_count(), 1);
  auto red = reduce(n, a, c);
  ASSERT_TRUE(red.ok());
  EXPECT_DOUBLE_EQ(red->at.mean.x, 2.0);
  EXPECT_EQ(red->at.cov.norm(), 0.0);
}

// The readers' bounds, on each side of each bound.
TEST(Finite, ReadersRefuseMagnitudesPastTheirBounds) {
  struct Case {
    std::string text;
    bool ok;
    std::string message;  // for refusals: a part of the message after "f:LINE: "
  };
  const std::vector<Case> cases = {
      {"at A a b 1e9 -1e9 0 sigma 1e9 1e9 1e4\n", true, ""},
      {"at A a b 1.0001e9 0 0 sigma 1 1 1\n", false, "x '1.0001e9' is beyond the magnitude"},
      {"at A a b 0 0 1e5 sigma 1 1 1\n", false, "theta '1e5' is beyond"},
      {"at A a b 0 0 0 sigma 1 2e9 1\n", false, "standard deviation '2e9' is beyond"},
      {"at A a b 0 0 0 cov 2e18 0 0 1 0 1\n", false, "covariance entry '2e18' is beyond"},
      {"VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 -3e9 0\n", false, "y '-3e9' is beyond"},
      {"EDGE_SE2 0 1 1 0 0 2e18 0 0 1 0 1\n", false, "information entry '2e18' is beyond"},
      {"EDGE_SE2 0 1 1 0 0 1e-19 0 0 1 0 1\n", false, "a variance exceeds 1e+18"},
      {"EDGE_SE2 0 1 1 0 0 1e-17 0 0 1 0 1\n", true, ""},
      {"EDGE3 0 1 1 0 0 0 0 2e4\n", false, "yaw '2e4' is beyond"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.text);
    auto r = io::parse_network(c.text, "f");
    ASSERT_EQ(r.ok(), c.ok) << (r.ok() ? "" : r.error().message);
    if (!c.ok) EXPECT_NE(r.error().message.find(c.message), std::string::npos) << r.error().message;
  }
}

TEST(Finite, ANativeFileMayNotHoldG2oRecords) {
  // The fuzzer's abort: "0" is a named frame and then a g2o vertex id.
  auto r = io::parse_network(
      "at A 0 1 1 0 0 sigma 0.1 0.1 0.1\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n", "mixed.atn");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().message,
            "mixed.atn:2: EDGE_SE2 is a g2o/TORO record in a native-format file (its first record "
            "is native); a file holds one format");
  io::ReadOptions skip;
  skip.skip_bad_ats = true;
  EXPECT_FALSE(io::parse_network("frame 0\nVERTEX_SE2 0 0 0 0\n", "m", skip).ok());
}

}  // namespace
}  // namespace atnet::graph
