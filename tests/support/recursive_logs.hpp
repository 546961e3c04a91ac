/// @file
/// @brief Synthetic logs for the recursive estimator's tests: the synthetic network's ATs in the
/// order a robot would log them, and the gap between two poses.
#pragma once

#include <algorithm>
#include <numeric>

#include "support/networks.hpp"

namespace atnet::test {

// The synthetic network's ATs in the order a robot would log them: each loop closure right
// after the motion that reaches its later frame.
template <class Pose>
graph::Network<Pose> in_log_order(const graph::Network<Pose>& in) {
  std::vector<graph::AtId> order(in.at_count());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](graph::AtId a, graph::AtId b) {
    return std::max(in.at(a).from, in.at(a).to) < std::max(in.at(b).from, in.at(b).to);
  });
  graph::Network<Pose> out;
  for (const auto& f : in.frames()) out.add_frame(f.name, f.initial).value();
  for (graph::AtId k : order) {
    const auto& e = in.at(k);
    out.add_at(e.name, e.from, e.to, e.at, e.file_noise).value();
  }
  return out;
}

template <class Pose>
Synthetic<Pose> synthetic(int frames, int closures, bool angular_error,
                                std::uint64_t seed = 3) {
  SyntheticOptions o;
  o.frames = frames;
  o.loop_closures = closures;
  o.angular_error = angular_error;
  o.seed = seed;
  auto s = synthetic_network<Pose>(o);
  s.network = in_log_order(s.network);
  return s;
}

template <class Pose>
double pose_gap(const Pose& a, const Pose& b) {
  return minus(a, b).cwiseAbs().maxCoeff();
}

}  // namespace atnet::test
