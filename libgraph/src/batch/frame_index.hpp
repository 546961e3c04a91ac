// Internal to libgraph: the frames as the stacked state's blocks — each free frame's block (−1 for
// a reference frame), the block pairs the ATs join, the names for messages, and the check that
// every frame is joined to a reference.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "atnet/expected.hpp"
#include "atnet/graph/network/network.hpp"

namespace atnet::graph::detail {

struct Index {
  std::vector<int> block;  // per frame: its block, or −1 for a reference frame
  int free = 0;
};

// The name of the frame whose block is `b` ("?" if none), given each frame's block.
template <class Pose>
std::string frame_of_block(const Network<Pose>& net, const std::vector<int>& block, int b) {
  for (FrameId f = 0; f < net.frame_count() && f < static_cast<FrameId>(block.size()); ++f)
    if (block[f] == b) return net.frame(f).name;
  return "?";
}
template <class Pose>
std::string frame_of_block(const Network<Pose>& net, const Index& ix, int b) {
  return frame_of_block(net, ix.block, b);
}

// "N frame(s) are not connected to the reference frame 'r' by any chain of ATs: a, b, ..." for
// `count` items of which `listed` are named (callers list the first few).
inline std::string not_connected_message(int count, const std::string& items,
                                         const std::string& reference,
                                         const std::vector<std::string>& listed) {
  std::string msg = std::to_string(count) + " " + items +
                    " not connected to the reference frame '" + reference +
                    "' by any chain of ATs: ";
  for (std::size_t k = 0; k < listed.size(); ++k) msg += (k ? ", " : "") + listed[k];
  if (count > static_cast<int>(listed.size())) msg += ", ...";
  return msg;
}

inline Index index_frames(int frames, const std::vector<FrameId>& ref) {
  Index ix;
  std::vector<char> is_ref(frames, 0);
  for (FrameId f : ref) is_ref[f] = 1;
  ix.block.resize(frames);
  for (int f = 0; f < frames; ++f) ix.block[f] = is_ref[f] ? -1 : ix.free++;
  return ix;
}

template <class Pose>
std::vector<std::pair<int, int>> block_pairs(const Network<Pose>& net, const Index& ix) {
  std::vector<std::pair<int, int>> pairs;
  pairs.reserve(net.at_count());
  for (const auto& e : net.ats()) {
    const int a = ix.block[e.from], b = ix.block[e.to];
    if (a >= 0 && b >= 0 && a != b) pairs.push_back({a, b});
  }
  return pairs;
}

// Every frame connected to a reference frame by a chain of ATs, or an Error naming the first
// few that are not (estimate.cpp).
template <class Pose>
Status check_connected(const Network<Pose>& net, const std::vector<FrameId>& ref);

}  // namespace atnet::graph::detail
