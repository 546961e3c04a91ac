/// @file
/// @brief Synthetic logs and corrupted ones. A Manhattan-world log: a robot on a unit grid (straight on, or a 90° turn
/// with probability 0.15 each way, per step), odometry between consecutive poses, and loop
/// closures to the last visit of a cell (more than 10 steps ago, with a given probability); every
/// AT is the true relation plus a draw from its covariance. The truth comes with it, so the
/// estimators' errors can be measured.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "atnet/graph/network/network.hpp"

namespace atnet::graph {

struct ManhattanOptions {
  int poses = 400;
  std::uint64_t seed = 1;
  double loop_closure_probability = 0.5;
  Eigen::Vector3d sigma{0.05, 0.05, 0.01};  ///< standard deviations of x, y, θ of every AT
};

struct ManhattanWorld {
  /// Frames "0" .. "n-1" with dead-reckoned initial poses (frame 0 fixed at the origin), the
  /// noisy ATs.
  Network2 network;
  /// The same frames at their true poses, the same ATs with their true means.
  Network2 truth;
  int loop_closures = 0;
};

/// An Error for poses < 1, a probability outside [0, 1] or standard deviations that are not
/// positive.
Expected<ManhattanWorld> manhattan_world(const ManhattanOptions& options);

/// How false loop closures are placed (the cases of the outlier benchmarks of the literature):
enum class FalseClosureKind {
  kRandom,   ///< between two frames drawn at random, with a random relation
  kLocal,    ///< to a frame 2–20 steps ahead, the relation of the frames' poses off by 1–5 m
  kGrouped,  ///< in groups: frames i+k → j+k (k < group size) all with one random relation
};

struct FalseClosureOptions {
  FalseClosureKind kind = FalseClosureKind::kRandom;
  /// As many false ATs as this fraction of the network's loop closures (ATs that are not
  /// odometry: outliers.hpp's is_odometry), rounded; at least one for a positive fraction.
  double fraction = 0.1;
  std::uint64_t seed = 1;
  int group_size = 10;
  /// Random relations: translations uniform in a cube of this half-width (metres); rotations
  /// uniform (2-D: θ in [−π, π); 3-D: a uniform unit quaternion).
  double extent = 10.0;
};

template <class Pose>
struct CorruptedNetwork {
  Network<Pose> network;          ///< the given one with the false ATs appended ("false<k>")
  std::vector<AtId> false_ats;    ///< their ids in `network`
};

/// Appends false loop closures to a network: each has the information (and covariance) of a real
/// loop closure of the network drawn at random (of any AT if it has none). Local ones take the
/// frames' relation from their initial poses (composed odometry where a frame has none). An
/// Error for a fraction outside [0, 1], a group size below 1 or a network of fewer than 4 frames.
template <class Pose>
Expected<CorruptedNetwork<Pose>> add_false_closures(const Network<Pose>& network,
                                                    const FalseClosureOptions& options);

}  // namespace atnet::graph
