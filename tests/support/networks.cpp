#include "networks.hpp"

#include <gtest/gtest.h>

namespace atnet::test {

template <class Pose>
Synthetic<Pose> synthetic_network(const SyntheticOptions& o) {
  constexpr int N = Pose::kDof;
  constexpr int kT = N == 3 ? 2 : 3;
  Rng rng(o.seed);
  Synthetic<Pose> s;
  auto step = [&]() {
    typename Pose::Tangent d;
    for (int k = 0; k < N; ++k) d(k) = 0.3 * rng.normal();
    d(0) += 1.0;
    return plus(Pose(), d);
  };
  s.truth.push_back(Pose());
  for (int f = 1; f < o.frames; ++f) s.truth.push_back(compose(s.truth.back(), step()));
  for (int f = 0; f < o.frames; ++f) s.network.add_frame(std::to_string(f), s.truth[f]);
  auto measure = [&](int i, int j) {
    typename Pose::Covariance C = random_covariance<N>(rng, o.sigma);
    if (!o.angular_error) {
      C.template bottomRows<N - kT>().setZero();
      C.template rightCols<N - kT>().setZero();
    }
    ApproxTransform<Pose> a{between(s.truth[i], s.truth[j]), C};
    a.mean = AtSampler<Pose>(a).draw(rng);
    s.network.add_at("", i, j, a).value();
  };
  for (int f = 1; f < o.frames; ++f) measure(f - 1, f);
  for (int k = 0; k < o.loop_closures; ++k) {
    const int i = static_cast<int>(rng.uniform() * o.frames);
    int j = static_cast<int>(rng.uniform() * o.frames);
    if (j == i) j = (i + 2) % o.frames;
    measure(i, j);
  }
  // Initial estimates from odometry (so they are not the truth).
  Pose p = s.truth.front();
  s.network.frames()[0].initial = p;
  for (int f = 1; f < o.frames; ++f) {
    p = compose(p, s.network.at(f - 1).at.mean);
    s.network.frames()[f].initial = p;
  }
  return s;
}

graph::Network<Pose2> series_parallel() {
  graph::Network<Pose2> n;
  for (const char* f : {"a", "b", "c", "d"}) EXPECT_TRUE(n.add_frame(f).ok());
  auto cov = [](double sx, double sy, double rho) {
    Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
    C(0, 0) = sx * sx, C(1, 1) = sy * sy, C(0, 1) = C(1, 0) = rho * sx * sy;
    return C;
  };
  EXPECT_TRUE(n.add_at("A", 0, 1, AT2{Pose2(1.0, 0.1, 0.3), cov(0.1, 0.05, 0.3)}).ok());
  EXPECT_TRUE(n.add_at("B", 1, 2, AT2{Pose2(0.9, -0.2, 0.2), cov(0.08, 0.07, -0.2)}).ok());
  EXPECT_TRUE(n.add_at("C", 0, 2, AT2{Pose2(1.8, 0.5, 0.5), cov(0.2, 0.15, 0.1)}).ok());
  EXPECT_TRUE(n.add_at("D", 2, 3, AT2{Pose2(0.5, 0.4, -0.1), cov(0.05, 0.09, 0.0)}).ok());
  return n;
}

template Synthetic<Pose2> synthetic_network(const SyntheticOptions&);
template Synthetic<Pose3> synthetic_network(const SyntheticOptions&);

}  // namespace atnet::test
