/// @file
/// @brief Synthetic networks for the estimator tests: a random walk of true poses, odometry ATs
/// and loop closures, each measured with its own (full, correlated) covariance.
#pragma once

#include "atnet/graph/network/network.hpp"
#include "support/poses.hpp"

namespace atnet::test {

struct SyntheticOptions {
  int frames = 100;
  int loop_closures = 30;
  double sigma = 0.05;        ///< covariance scale
  bool angular_error = true;  ///< false: rotations exactly known (the paper's linear case)
  std::uint64_t seed = 1;
};

template <class Pose>
struct Synthetic {
  graph::Network<Pose> network;
  std::vector<Pose> truth;
};

template <class Pose>
Synthetic<Pose> synthetic_network(const SyntheticOptions& o);

/// a → b → c and a → c in parallel (consistent rotations: 0.3 + 0.2 = 0.5), then c → d; rotations
/// exact (no angular error: every estimator's answer is the one linear answer), translations
/// uncertain with full covariances. ATs A, B, C, D.
graph::Network<Pose2> series_parallel();

}  // namespace atnet::test
