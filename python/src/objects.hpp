// The library's objects as Python holds them: a network of either dimension with its read
// report, and a recursive estimator of either dimension (shared, so Python may keep several
// references).
#pragma once

#include <memory>
#include <string>
#include <vector>
#include <variant>

#include "atnet/graph/network/network.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/io/network_io.hpp"
#include "atnet/tasks/solve_request.hpp"
#include "convert.hpp"

namespace atnet::python {

/// The names of a network's frames, or of its ATs, in their order.
template <class Pose>
std::vector<std::string> frame_names(const graph::Network<Pose>& n) {
  std::vector<std::string> names;
  for (const auto& f : n.frames()) names.push_back(f.name);
  return names;
}
template <class Pose>
std::vector<std::string> at_names(const graph::Network<Pose>& n) {
  std::vector<std::string> names;
  for (const auto& e : n.ats()) names.push_back(e.name);
  return names;
}

template <class Pose>
using NetPtr = std::shared_ptr<const graph::Network<Pose>>;

struct Network {
  std::variant<NetPtr<Pose2>, NetPtr<Pose3>> net;
  io::ReadReport report;
  int dimension() const { return net.index() == 0 ? 2 : 3; }
};

/// The network a request asks questions of: calibrated, and cleared of false ATs when
/// `remove_outliers` and asked (a copy; the caller's network is unchanged; the network itself
/// when nothing is asked), and the preparation's reports. atnet.Error for the library's Errors.
template <class Pose>
std::pair<NetPtr<Pose>, tasks::Prepared> prepared_copy(const NetPtr<Pose>& n,
                                                       const tasks::SolveRequest& so,
                                                       bool remove_outliers) {
  if (!so.calibrate && !(so.outliers && remove_outliers)) return {n, {}};
  graph::Network<Pose> copy = *n;
  auto prepared = unwrap(tasks::prepare_in_place(copy, so, remove_outliers, nullptr));
  return {std::make_shared<const graph::Network<Pose>>(std::move(copy)), std::move(prepared)};
}

template <class Pose>
using EstimatorPtr = std::shared_ptr<graph::RecursiveEstimator<Pose>>;

struct Recursive {
  std::variant<EstimatorPtr<Pose2>, EstimatorPtr<Pose3>> r;
  int dimension() const { return r.index() == 0 ? 2 : 3; }
};

}  // namespace atnet::python
