// Internal to libgraph: the batch solve's start (start.cpp), shared with the estimator.
#pragma once

#include <optional>
#include <vector>

#include "atnet/graph/batch/estimate.hpp"
#include "batch/frame_index.hpp"
#include "batch/normal_equations.hpp"
#include "batch/weights.hpp"

namespace atnet::graph::detail {

// Prim's algorithm outward from the reference frames over the most certain ATs (smallest
// covariance trace first); poses by compounding. Frames already placed keep their pose.
template <class Pose>
void grow_tree(const Network<Pose>& net, const std::vector<FrameId>& ref,
               std::vector<std::optional<Pose>>& pose);

// initial_values on the free frames' index `ix` (of `ref`) and its analysed block pattern (the
// estimator shares both with its normal equations).
template <class Pose>
Expected<std::vector<Pose>> start_values(const Network<Pose>& net, const std::vector<FrameId>& ref,
                                         Initialisation how, Initialisation* used,
                                         const Weights<Pose>& w, const Index& ix,
                                         const PatternPtr& pattern);

}  // namespace atnet::graph::detail
