#include "reduce/blocks.hpp"

#include <algorithm>
#include <functional>

namespace atnet::graph::detail {

std::vector<int> edges_between(int n, const std::vector<std::pair<int, int>>& ends,
                               const std::vector<char>& alive, int s, int t,
                               std::vector<char>* bridge) {
  std::vector<std::vector<int>> inc(n);
  for (int e = 0; e < static_cast<int>(ends.size()); ++e) {
    if (!alive[e]) continue;
    inc[ends[e].first].push_back(e);
    inc[ends[e].second].push_back(e);
  }
  std::vector<int> disc(n, -1), low(n, 0);
  std::vector<std::vector<int>> blocks;
  std::vector<int> edge_stack;
  struct Frame {
    int v, parent_edge;
    std::size_t next;
  };
  std::vector<Frame> dfs = {{s, -1, 0}};
  int time = 0;
  disc[s] = low[s] = time++;
  while (!dfs.empty()) {
    Frame& f = dfs.back();
    if (f.next < inc[f.v].size()) {
      const int e = inc[f.v][f.next++];
      if (e == f.parent_edge) continue;
      const int w = ends[e].first == f.v ? ends[e].second : ends[e].first;
      if (disc[w] < 0) {
        edge_stack.push_back(e);
        disc[w] = low[w] = time++;
        dfs.push_back({w, e, 0});
      } else if (disc[w] < disc[f.v]) {
        edge_stack.push_back(e);
        low[f.v] = std::min(low[f.v], disc[w]);
      }
      continue;
    }
    const Frame done = f;
    dfs.pop_back();
    if (dfs.empty()) break;
    Frame& parent = dfs.back();
    low[parent.v] = std::min(low[parent.v], low[done.v]);
    if (low[done.v] >= disc[parent.v]) {
      std::vector<int> block;
      while (true) {
        const int e = edge_stack.back();
        edge_stack.pop_back();
        block.push_back(e);
        if (e == done.parent_edge) break;
      }
      blocks.push_back(std::move(block));
    }
  }
  if (disc[t] < 0) return {};
  // BFS in the block-cut tree: frame nodes 0..n-1, block nodes n..n+B-1.
  const int B = static_cast<int>(blocks.size());
  std::vector<std::vector<int>> frame_blocks(n);
  std::vector<std::vector<int>> block_frames(B);
  for (int b = 0; b < B; ++b) {
    for (int e : blocks[b]) {
      for (int v : {ends[e].first, ends[e].second}) {
        if (frame_blocks[v].empty() || frame_blocks[v].back() != b) frame_blocks[v].push_back(b);
        block_frames[b].push_back(v);
      }
    }
  }
  std::vector<int> prev(n + B, -2);
  std::vector<int> queue = {s};
  prev[s] = -1;
  for (std::size_t qi = 0; qi < queue.size() && prev[t] == -2; ++qi) {
    const int x = queue[qi];
    const auto& next = x < n ? frame_blocks[x] : block_frames[x - n];
    for (int y : next) {
      const int node = x < n ? y + n : y;
      if (prev[node] != -2) continue;
      prev[node] = x;
      queue.push_back(node);
    }
  }
  std::vector<int> keep;
  if (bridge) bridge->assign(ends.size(), 0);
  for (int x = t; x != -1; x = prev[x]) {
    if (x < n) continue;
    const auto& b = blocks[x - n];
    keep.insert(keep.end(), b.begin(), b.end());
    if (bridge && b.size() == 1) (*bridge)[b.front()] = 1;
  }
  return keep;
}

}  // namespace atnet::graph::detail
