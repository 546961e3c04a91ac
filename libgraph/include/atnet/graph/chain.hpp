/// @file
/// @brief The paper's algebra along a path of frames (Section 3, Fig. 1): the ATs between each
/// pair of consecutive frames (reversed where they point backwards, Eqs. 5–7; merged where there
/// are several, Eqs. 8–10) compounded from the first frame on (Eqs. 1–4, or the unscented
/// transform of the whole compound), each frame's AT relative to the first on the way, then
/// merged with sensed ATs between the path's ends — `atnet chain`'s computation.
#pragma once

#include <string>
#include <vector>

#include "atnet/approx_transform.hpp"
#include "atnet/expected.hpp"
#include "atnet/graph/network/network.hpp"
#include "atnet/graph/options.hpp"
#include "atnet/graph/uncertainty/trust.hpp"

namespace atnet::graph {

template <class Pose>
struct PathStep {
  FrameId to = -1;             ///< the path's frame reached
  std::string expression;      ///< e.g. A ⊕ (B ⊗ C^R): the ATs compounded so far
  ApproxTransform<Pose> at;    ///< `to` relative to the path's first frame
};

template <class Pose>
struct PathMerge {
  std::string sensed_name;        ///< the AT's name, with ^R where it points from the last frame
  ApproxTransform<Pose> sensed;   ///< oriented first → last
  std::string expression;         ///< (…) ⊗ S
  ApproxTransform<Pose> merged;   ///< the result after this merge
};

template <class Pose>
struct PathResult {
  std::vector<PathStep<Pose>> steps;    ///< one per frame after the first
  std::vector<PathMerge<Pose>> merges;  ///< one per sensed AT, in order
  std::string expression;               ///< the whole computation
  ApproxTransform<Pose> at;             ///< the last frame relative to the first, after merges
  std::vector<std::string> warnings;    ///< about `at` (trust.hpp)
};

/// The path's structure: at least two frames, an AT between each consecutive pair, and each
/// sensed AT between the first and last frame (either direction). An Error names what is missing.
template <class Pose>
Status check_path(const Network<Pose>& network, const std::vector<FrameId>& path,
                  const std::vector<AtId>& sensed = {});

/// The compound along `path`, then merged with each of `sensed` (after check_path; an Error also
/// for a merge or compound that fails numerically).
template <class Pose>
Expected<PathResult<Pose>> compound_path(const Network<Pose>& network,
                                         const std::vector<FrameId>& path,
                                         const std::vector<AtId>& sensed = {},
                                         ChainMethod method = ChainMethod::kFirstOrder,
                                         const TrustOptions& trust = {});

}  // namespace atnet::graph
