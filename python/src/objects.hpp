// The library's objects as Python holds them: a network of either dimension with its read
// report, and a recursive estimator of either dimension (shared, so Python may keep several
// references).
#pragma once

#include <memory>
#include <variant>

#include "atnet/graph/network.hpp"
#include "atnet/graph/recursive.hpp"
#include "atnet/io/network_io.hpp"

namespace atnet::python {

template <class Pose>
using NetPtr = std::shared_ptr<const graph::Network<Pose>>;

struct Network {
  std::variant<NetPtr<Pose2>, NetPtr<Pose3>> net;
  io::ReadReport report;
  int dimension() const { return net.index() == 0 ? 2 : 3; }
};

template <class Pose>
using EstimatorPtr = std::shared_ptr<graph::RecursiveEstimator<Pose>>;

struct Recursive {
  std::variant<EstimatorPtr<Pose2>, EstimatorPtr<Pose3>> r;
  int dimension() const { return r.index() == 0 ? 2 : 3; }
};

}  // namespace atnet::python
