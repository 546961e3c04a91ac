// Internal to the reducer: the part of a network that matters between two frames, from its
// block-cut tree (the biconnected blocks on the path between them).
#pragma once

#include <utility>
#include <vector>

namespace atnet::graph::detail {

// The edges (indices into `ends`) that lie on some simple path between s and t: the edges of the
// biconnected blocks on the block-cut tree's path from s to t. Empty if t is not reachable.
// With `bridge`, marks the kept edges that are blocks of their own: removing one would
// disconnect s from t.
std::vector<int> edges_between(int n, const std::vector<std::pair<int, int>>& ends,
                               const std::vector<char>& alive, int s, int t,
                               std::vector<char>* bridge = nullptr);

}  // namespace atnet::graph::detail
