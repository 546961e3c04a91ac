#include "atnet/graph/reduce/reduce.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <optional>
#include <limits>
#include <memory>
#include <numeric>
#include <set>
#include <unordered_map>

#include "atnet/covariance.hpp"

namespace atnet::graph {
namespace {

// ---- expressions: a DAG of binary nodes, rendered once at the end --------------------------

enum class NodeKind { kLeaf, kArm, kCompound, kMerge };

struct ExprRef {
  int node = -1;
  bool reversed = false;
  ExprRef flipped() const { return {node, !reversed}; }
};

struct ExprNode {
  NodeKind kind;
  std::string name;           // leaves and Delta-Y arms
  int at = -1;                // leaves: the network's AT id
  std::vector<ExprRef> args;  // compound/merge: 2; arms: the triangle's three sides
  int min_leaf;               // the smallest AT id below, to order merge operands like the paper
};

class Expressions {
 public:
  ExprRef leaf(const std::string& name, int at) {
    nodes_.push_back({NodeKind::kLeaf, name, at, {}, at});
    return {static_cast<int>(nodes_.size()) - 1, false};
  }
  ExprRef arm(const std::string& name, std::vector<ExprRef> sides) {
    int m = std::numeric_limits<int>::max();
    for (const auto& s : sides) m = std::min(m, nodes_[s.node].min_leaf);
    nodes_.push_back({NodeKind::kArm, name, -1, std::move(sides), m});
    return {static_cast<int>(nodes_.size()) - 1, false};
  }
  ExprRef binary(NodeKind k, ExprRef a, ExprRef b) {
    const int m = std::min(nodes_[a.node].min_leaf, nodes_[b.node].min_leaf);
    nodes_.push_back({k, "", -1, {a, b}, m});
    return {static_cast<int>(nodes_.size()) - 1, false};
  }
  int min_leaf(ExprRef r) const { return nodes_[r.node].min_leaf; }

  // Renders with reversal pushed to the leaves ((A ⊕ B)^R = B^R ⊕ A^R, (A ⊗ B)^R = A^R ⊗ B^R)
  // and associative runs flattened; iterative, so a chain of 10⁵ ATs cannot overflow the stack.
  // `max_len` > 0 stops after about that many bytes and ends the text with "…".
  std::string render(ExprRef root, bool ascii, std::size_t max_len = 0) const {
    const char* oplus = ascii ? " + " : " \u2295 ";
    const char* otimes = ascii ? " * " : " \u2297 ";
    struct Item {
      ExprRef ref;
      NodeKind parent;
      const char* text;  // non-null: emit this
    };
    std::string out;
    std::vector<Item> stack = {{root, NodeKind::kLeaf, nullptr}};
    while (!stack.empty()) {
      if (max_len && out.size() >= max_len) {
        out += "\u2026";
        break;
      }
      const Item it = stack.back();
      stack.pop_back();
      if (it.text) {
        out += it.text;
        continue;
      }
      const ExprNode& n = nodes_[it.ref.node];
      if (n.kind == NodeKind::kLeaf || n.kind == NodeKind::kArm) {
        out += n.name;
        if (it.ref.reversed) out += "^R";
        continue;
      }
      const bool paren = it.parent != NodeKind::kLeaf && it.parent != n.kind;
      ExprRef first = n.args[0], second = n.args[1];
      if (it.ref.reversed) {
        first = first.flipped(), second = second.flipped();
        if (n.kind == NodeKind::kCompound) std::swap(first, second);
      }
      if (paren) stack.push_back({{}, n.kind, ")"});
      stack.push_back({second, n.kind, nullptr});
      stack.push_back({{}, n.kind, n.kind == NodeKind::kCompound ? oplus : otimes});
      stack.push_back({first, n.kind, nullptr});
      if (paren) stack.push_back({{}, n.kind, "("});
    }
    return out;
  }

  // The network's AT ids below a node (each once).
  std::vector<int> leaves(ExprRef root) const {
    std::vector<int> out;
    std::vector<char> seen(nodes_.size(), 0);
    std::vector<int> stack = {root.node};
    while (!stack.empty()) {
      const int i = stack.back();
      stack.pop_back();
      if (seen[i]) continue;
      seen[i] = 1;
      if (nodes_[i].kind == NodeKind::kLeaf) out.push_back(nodes_[i].at);
      for (const auto& a : nodes_[i].args) stack.push_back(a.node);
    }
    std::sort(out.begin(), out.end());
    return out;
  }

 private:
  std::vector<ExprNode> nodes_;
};

// ---- blocks between two frames ----------------------------------------------------------------

// The edges (indices into `ends`) that lie on some simple path between s and t: the edges of the
// biconnected blocks on the block-cut tree's path from s to t. Empty if t is not reachable.
// With `bridge`, marks the kept edges that are blocks of their own: removing one would
// disconnect s from t.
std::vector<int> edges_between(int n, const std::vector<std::pair<int, int>>& ends,
                               const std::vector<char>& alive, int s, int t,
                               std::vector<char>* bridge = nullptr) {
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

// ---- the working graph ------------------------------------------------------------------------

template <class Pose>
struct WorkEdge {
  int u, v;
  ApproxTransform<Pose> at;  // u → v
  ExprRef expr;              // for u → v
  bool alive = true;
  long born = 0;  // when a step made it: the order deletion breaks ties in
};

template <class Pose>
class Reducer {
 public:
  Reducer(std::shared_ptr<Expressions> ex, int frames, int s, int t, const ReduceOptions& o,
          std::vector<std::string>* steps)
      : ex_(std::move(ex)), inc_(frames), degree_(frames, 0), s_(s), t_(t), options_(o),
        steps_(steps) {
    for (int x = 0; x < frames; ++x) triangle_work_.insert(x);
  }

  // Room for `ats` ATs: every step kills before it adds and reuses the slots it freed, so the
  // store never outgrows the ATs it started with.
  void reserve(std::size_t ats) { edges_.reserve(ats); }

  // A copy for trying a deletion: same state, no step log.
  Reducer trial() const {
    Reducer r = *this;
    r.steps_ = nullptr;
    return r;
  }

  Status add(int u, int v, const ApproxTransform<Pose>& at, ExprRef expr) {
    const std::uint64_t key = pair_key(u, v);
    if (auto it = pair_.find(key); it != pair_.end() && edges_[it->second].alive) {
      // The merge is evaluated in the direction of its first operand (the one with the
      // paper's earlier AT), so the numbers follow the expression: G ⊗ S^R, not (G^R ⊗ S)^R.
      WorkEdge<Pose>& f = edges_[it->second];
      const bool new_first = ex_->min_leaf(expr) < ex_->min_leaf(f.expr);
      if (new_first && f.u != u) {
        f.at = reverse(f.at);
        f.expr = f.expr.flipped();
        std::swap(f.u, f.v);
      }
      const bool same = f.u == u;
      const ApproxTransform<Pose> oriented = same ? at : reverse(at);
      const ExprRef ref = same ? expr : expr.flipped();
      auto m = new_first ? merge(oriented, f.at, options_.exact_tolerance)
                         : merge(f.at, oriented, options_.exact_tolerance);
      const ExprRef node = new_first ? ex_->binary(NodeKind::kMerge, ref, f.expr)
                                     : ex_->binary(NodeKind::kMerge, f.expr, ref);
      if (!m) return Error{m.error().message + " in " + ex_->render(node, false, 300)};
      f.at = std::move(m).value();
      f.expr = node;
      ++parallel_;
      log("parallel: " + ex_->render(node, false, 200));
      touch(u);
      touch(v);
      return {};
    }
    // A dead AT's slot is reused: the store stays the size of the most ATs alive at once (the
    // network's), not of every AT the steps ever made.
    int id;
    if (!free_.empty()) {
      id = free_.back();
      free_.pop_back();
      edges_[id] = {u, v, at, expr, true, born_++};
    } else {
      id = static_cast<int>(edges_.size());
      edges_.push_back({u, v, at, expr, true, born_++});
    }
    pair_[key] = id;
    inc_[u].push_back(id);
    inc_[v].push_back(id);
    ++degree_[u], ++degree_[v], ++alive_;
    touch(u);
    touch(v);
    return {};
  }

  void kill(int e) {
    WorkEdge<Pose>& w = edges_[e];
    if (!w.alive) return;
    w.alive = false;
    --degree_[w.u], --degree_[w.v], --alive_;
    pair_.erase(pair_key(w.u, w.v));
    for (int x : {w.u, w.v}) {  // (so that no list names the slot when it is reused)
      auto& list = inc_[x];
      list.erase(std::find(list.begin(), list.end(), e));
    }
    free_.push_back(e);
    touch(w.u);
    touch(w.v);
  }

  // Series and parallel steps until none applies.
  Status series_parallel() {
    while (!work_.empty()) {
      const int x = work_.back();
      work_.pop_back();
      if (x == s_ || x == t_) continue;
      if (degree_[x] == 1) {
        kill(alive_edges(x)[0]);
      } else if (degree_[x] == 2) {
        if (Status st = series(x); !st) return st;
      }
    }
    return {};
  }

  bool done() const { return alive_ == 1 && final_edge() >= 0; }

  int final_edge() const {
    auto it = pair_.find(pair_key(s_, t_));
    return it == pair_.end() || !edges_[it->second].alive ? -1 : it->second;
  }

  // Keep only what lies between the marked frames; returns, per edge id, whether it is now a
  // bridge between them (a block of its own, which no deletion may take).
  std::vector<char> prune() {
    std::vector<std::pair<int, int>> ends(edges_.size());
    std::vector<char> alive(edges_.size());
    for (std::size_t e = 0; e < edges_.size(); ++e) {
      ends[e] = {edges_[e].u, edges_[e].v};
      alive[e] = edges_[e].alive;
    }
    std::vector<char> bridge;
    const std::vector<int> keep =
        edges_between(static_cast<int>(inc_.size()), ends, alive, s_, t_, &bridge);
    std::vector<char> kept(edges_.size(), 0);
    for (int e : keep) kept[e] = 1;
    for (int e : alive_edge_ids())  // (in the order made: the steps that follow depend on it)
      if (!kept[e]) kill(e);
    return bridge;
  }

  // One Delta-Y transform of the best triangle with an unmarked corner of three ATs (that corner
  // then has two, and the series step that follows removes an AT); false if there is none.
  // Frames whose ATs changed are rescanned; the first 64 with such a triangle are compared.
  Expected<bool> delta_y() {
    int best_score = 0;
    int bp = -1, bq = -1, br = -1;
    int looked = 0;
    for (auto it = triangle_work_.begin(); it != triangle_work_.end() && best_score < 3 &&
                                           looked < 64;) {
      const int x = *it;
      int here = 0;
      if (degree_[x] >= 2) {
        std::vector<int> nb;
        for (int e : alive_edges(x)) nb.push_back(other(e, x));
        for (std::size_t i = 0; i < nb.size(); ++i) {
          for (std::size_t j = i + 1; j < nb.size(); ++j) {
            if (!has_pair(nb[i], nb[j])) continue;
            int score = 0;
            for (int v : {x, nb[i], nb[j]}) score += (v != s_ && v != t_ && degree_[v] == 3);
            here = std::max(here, score);
            if (score > best_score) best_score = score, bp = x, bq = nb[i], br = nb[j];
          }
        }
      }
      if (here == 0) {
        it = triangle_work_.erase(it);  // rescanned when one of its ATs changes
      } else {
        ++looked;
        ++it;
      }
    }
    if (best_score == 0) return false;
    const int p = bp, q = bq, r = br;
    auto oriented = [&](int a, int b) {  // the AT a → b of the alive edge between them
      const WorkEdge<Pose>& e = edges_[pair_.at(pair_key(a, b))];
      if (e.u == a) return std::make_pair(e.at, e.expr);
      return std::make_pair(reverse(e.at), e.expr.flipped());
    };
    const auto [A, eA] = oriented(p, q);
    const auto [B, eB] = oriented(p, r);
    const auto [C, eC] = oriented(q, r);
    auto dy = delta_y_transform(A, B, C, options_.exact_tolerance, options_.consistent_delta_y);
    if (!dy) {
      return Error{"Delta-Y: the triangle " + ex_->render(eA, false, 200) + ", " +
                   ex_->render(eB, false, 200) + ", " + ex_->render(eC, false, 200) + ": " +
                   dy.error().message};
    }
    ++delta_y_count_;
    clipped_ += dy->clipped;
    one_pass_ += options_.consistent_delta_y && dy->iterations == 0;
    const std::string label = "Y" + std::to_string(delta_y_count_);
    const int X = static_cast<int>(inc_.size());
    inc_.emplace_back();
    degree_.push_back(0);
    for (int e : {pair_.at(pair_key(p, q)), pair_.at(pair_key(p, r)), pair_.at(pair_key(q, r))})
      kill(e);
    const std::vector<ExprRef> sides = {eA, eB, eC};
    const ExprRef arm_p = ex_->arm(label + "p", sides);
    const ExprRef arm_q = ex_->arm(label + "q", sides);
    const ExprRef arm_r = ex_->arm(label + "r", sides);
    if (Status st = add(p, X, dy->p_to_x, arm_p); !st) return Error{st.message()};
    if (Status st = add(X, q, dy->x_to_q, arm_q); !st) return Error{st.message()};
    if (Status st = add(X, r, dy->x_to_r, arm_r); !st) return Error{st.message()};
    if (steps_) {
      std::string note = "Delta-Y " + label + ": the triangle of A = " +
                         ex_->render(eA, false, 200) + ", B = " + ex_->render(eB, false, 200) +
                         ", C = " + ex_->render(eC, false, 200) + " becomes the star " + label +
                         "p, " + label + "q, " + label +
                         "r around a new frame (A' = A \u2297 (B \u2295 C^R), B' = B \u2297 (A "
                         "\u2295 C), C' = C \u2297 (A^R \u2295 B))";
      if (dy->clipped) note += "; a half-sum covariance was indefinite and was clipped to PSD";
      steps_->push_back(std::move(note));
    }
    return true;
  }

  void log(const std::string& step) {
    if (steps_) steps_->push_back(step);
  }

  // The alive edges in the order they were made (the network's in its order, then each step's),
  // whatever slots they occupy. Deletion's ties (real logs repeat one covariance for thousands
  // of ATs) are broken in this order.
  std::vector<int> alive_edge_ids() const {
    std::vector<int> v;
    for (std::size_t e = 0; e < edges_.size(); ++e)
      if (edges_[e].alive) v.push_back(static_cast<int>(e));
    std::sort(v.begin(), v.end(), [&](int a, int b) { return edges_[a].born < edges_[b].born; });
    return v;
  }
  const WorkEdge<Pose>& edge(int e) const { return edges_[e]; }
  int s() const { return s_; }
  int alive_count() const { return alive_; }
  std::size_t frame_slots() const { return inc_.size(); }  // frames, Delta-Y centres included
  int frames_in_use() const {
    int n = 0;
    for (int d : degree_) n += d > 0;
    return n;
  }
  int delta_y_count() const { return delta_y_count_; }
  int series_count() const { return series_; }
  int parallel_count() const { return parallel_; }
  int clipped_count() const { return clipped_; }
  int one_pass_count() const { return one_pass_; }
  const Expressions& expressions() const { return *ex_; }

 private:
  static std::uint64_t pair_key(int a, int b) {
    if (a > b) std::swap(a, b);
    return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(a)) << 32) |
           static_cast<std::uint32_t>(b);
  }
  bool has_pair(int a, int b) const {
    auto it = pair_.find(pair_key(a, b));
    return it != pair_.end() && edges_[it->second].alive;
  }
  int other(int e, int x) const { return edges_[e].u == x ? edges_[e].v : edges_[e].u; }

  // x's ATs changed: a series step and a Delta-Y triangle may now exist there.
  void touch(int x) {
    work_.push_back(x);
    if (options_.strategy != ReduceStrategy::kDelete) triangle_work_.insert(x);
  }

  // The alive edges at x (a copy: the caller may kill them).
  std::vector<int> alive_edges(int x) const { return inc_[x]; }

  Status series(int w) {
    std::vector<int> two = alive_edges(w);
    if (ex_->min_leaf(edges_[two[1]].expr) < ex_->min_leaf(edges_[two[0]].expr)) {
      std::swap(two[0], two[1]);
    }
    const WorkEdge<Pose> e1 = edges_[two[0]], e2 = edges_[two[1]];
    const int u = other(two[0], w), v = other(two[1], w);
    const ApproxTransform<Pose> a1 = e1.v == w ? e1.at : reverse(e1.at);  // u → w
    const ExprRef r1 = e1.v == w ? e1.expr : e1.expr.flipped();
    const ApproxTransform<Pose> a2 = e2.u == w ? e2.at : reverse(e2.at);  // w → v
    const ExprRef r2 = e2.u == w ? e2.expr : e2.expr.flipped();
    kill(two[0]);
    kill(two[1]);
    const ExprRef node = ex_->binary(NodeKind::kCompound, r1, r2);
    auto c = finite_or_error(compound(a1, a2), "compounding " + ex_->render(node, false, 300));
    if (!c) return c.error();
    ++series_;
    log("series: " + ex_->render(node, false, 200));
    return add(u, v, c.value(), node);
  }

  std::shared_ptr<Expressions> ex_;
  std::vector<WorkEdge<Pose>> edges_;
  std::vector<int> free_;                // dead slots of edges_
  long born_ = 0;
  std::vector<std::vector<int>> inc_;  // per frame, its alive edges
  std::vector<int> degree_;
  std::unordered_map<std::uint64_t, int> pair_;
  std::vector<int> work_;
  std::set<int> triangle_work_;  // frames to scan for Delta-Y triangles, in id order
  int s_, t_;
  int alive_ = 0;
  int delta_y_count_ = 0, series_ = 0, parallel_ = 0, clipped_ = 0, one_pass_ = 0;
  const ReduceOptions& options_;
  std::vector<std::string>* steps_;  // null: no step log
};

// The variance a deletion minimises: the sum over the chosen components (default: position).
template <class Pose>
double trace_of(const ApproxTransform<Pose>& at, const std::vector<int>& comps) {
  constexpr int kPosition = Pose::kDof == 3 ? 2 : 3;
  if (comps.empty()) return at.cov.template topLeftCorner<kPosition, kPosition>().trace();
  double t = 0.0;
  for (int c : comps) t += at.cov(c, c);
  return t;
}

// Union-find for the spanning tree of the greedy deletion.
struct Forest {
  std::vector<int> parent;
  explicit Forest(int n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int root(int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  bool join(int a, int b) {
    a = root(a), b = root(b);
    if (a == b) return false;
    parent[a] = b;
    return true;
  }
};

// What the deletions did: the ATs deleted (as expressions) and the rounds they took.
struct Tally {
  std::vector<std::string> deleted;
  int rounds = 0;
};

// Reduces to completion (reduce.hpp, steps 2-4). Deletion tries every loop-forming AT on small
// cores when `exhaustive`; the trials themselves, and large cores, delete greedily.
template <class Pose>
Status finish(Reducer<Pose>& red, Tally& tally, const ReduceOptions& o, bool exhaustive) {
  while (true) {
    if (Status st = red.series_parallel(); !st) return st;
    if (red.done()) return {};
    if (o.strategy != ReduceStrategy::kDelete) {
      auto dy = red.delta_y();
      if (!dy) return Error{dy.error().message};
      if (*dy) continue;
    }
    if (o.strategy == ReduceStrategy::kDeltaY) {
      return Error{"series, parallel and Delta-Y steps cannot finish: " +
                   std::to_string(red.alive_count()) + " ATs between " +
                   std::to_string(red.frames_in_use()) +
                   " frames are left with no triangle to transform (strategy auto or delete "
                   "deletes loop-forming ATs)"};
    }
    const std::vector<char> bridge = red.prune();
    std::vector<int> loop_forming;
    for (int e : red.alive_edge_ids())
      if (!bridge[e]) loop_forming.push_back(e);
    if (loop_forming.empty()) {  // cannot happen: a core without loops is a chain
      return Error{"no loop-forming AT to delete among " + std::to_string(red.alive_count())};
    }
    ++tally.rounds;
    std::vector<int> chosen;
    if (exhaustive && red.alive_count() <= o.exhaustive_deletion_limit) {
      // Bridges are not candidates (a trial without one could not finish anyway).
      double best = std::numeric_limits<double>::infinity();
      int choice = -1;
      Status first_failure;  // ok until a trial fails
      for (int e : loop_forming) {
        Reducer<Pose> trial = red.trial();
        Tally ignored;
        trial.kill(e);
        trial.prune();
        if (Status st = finish(trial, ignored, o, false); !st) {
          if (first_failure.ok()) first_failure = st;
          continue;
        }
        const double tr = trace_of(trial.edge(trial.final_edge()).at, o.minimise);
        if (tr < best) best = tr, choice = e;
      }
      if (choice < 0) return first_failure;  // every deletion leads to the same error
      chosen.push_back(choice);
    } else {
      // Greedy round: keep a most-certain spanning tree of the core; of the ATs outside it (one
      // per independent loop) delete the least certain 5%, at least one.
      std::vector<int> order = red.alive_edge_ids();
      std::vector<double> tr(order.size());
      std::vector<int> rank(order.size());
      for (std::size_t k = 0; k < order.size(); ++k)
        tr[k] = trace_of(red.edge(order[k]).at, o.minimise);
      std::iota(rank.begin(), rank.end(), 0);
      std::sort(rank.begin(), rank.end(), [&](int a, int b) { return tr[a] < tr[b]; });
      Forest forest(static_cast<int>(red.frame_slots()));
      std::vector<int> outside;  // least certain last
      for (int k : rank) {
        const auto& e = red.edge(order[k]);
        if (!forest.join(e.u, e.v)) outside.push_back(order[k]);
      }
      const std::size_t n = std::max<std::size_t>(1, outside.size() / 20);
      chosen.assign(outside.end() - static_cast<std::ptrdiff_t>(std::min(n, outside.size())),
                    outside.end());
    }
    for (int e : chosen) {
      std::string what = red.expressions().render(red.edge(e).expr, false, 120);
      red.log("deletion: " + what);
      tally.deleted.push_back(std::move(what));
      red.kill(e);
    }
    red.prune();
  }
}

}  // namespace

namespace {

// The triangle's consistent sides (delta_y_transform's `consistent`): Gauss-Newton on the corners
// q and r relative to p from the starts given. Empty where a covariance is singular or the
// iteration does not converge in 50 steps.
template <class Pose>
std::optional<std::array<ApproxTransform<Pose>, 3>> consistent_sides(
    const ApproxTransform<Pose>& A, const ApproxTransform<Pose>& B,
    const ApproxTransform<Pose>& C, Pose xq, Pose xr, int* iterations) {
  constexpr int D = Pose::kDof;
  using Cov = typename Pose::Covariance;
  using Vec = typename Pose::Tangent;
  using Big = Eigen::Matrix<double, 2 * D, 2 * D>;
  using BigVec = Eigen::Matrix<double, 2 * D, 1>;
  std::array<Cov, 3> W;
  for (int k = 0; k < 3; ++k) {
    const Cov& S = (k == 0 ? A : k == 1 ? B : C).cov;
    const Eigen::LLT<Cov> llt(S);
    if (llt.info() != Eigen::Success || !(llt.matrixL().toDenseMatrix().diagonal().array() >
                                          1e-12 * S.diagonal().cwiseSqrt().array())
                                             .all())
      return std::nullopt;
    W[k] = llt.solve(Cov::Identity());
  }
  // J = [[I, 0], [0, I], [Jq, Jr]] over (δq, δr), whose Gauss-Newton matrix is H = Jᵀ W J.
  auto normal_matrix = [&W](const typename Pose::Jacobian& Jq, const typename Pose::Jacobian& Jr) {
    Big H;
    H.template topLeftCorner<D, D>() = W[0] + Jq.transpose() * W[2] * Jq;
    H.template bottomRightCorner<D, D>() = W[1] + Jr.transpose() * W[2] * Jr;
    H.template topRightCorner<D, D>() = Jq.transpose() * W[2] * Jr;
    H.template bottomLeftCorner<D, D>() = H.template topRightCorner<D, D>().transpose();
    return H;
  };
  for (int it = 1; it <= 50; ++it) {
    typename Pose::Jacobian Jq, Jr;
    const Pose qr = between(xq, xr, &Jq, &Jr);
    const Vec ra = minus(xq, A.mean), rb = minus(xr, B.mean), rc = minus(qr, C.mean);
    const Big H = normal_matrix(Jq, Jr);
    BigVec g;  // Jᵀ W r
    g.template head<D>() = W[0] * ra + Jq.transpose() * W[2] * rc;
    g.template tail<D>() = W[1] * rb + Jr.transpose() * W[2] * rc;
    const Eigen::LDLT<Big> ldlt(H);
    if (ldlt.info() != Eigen::Success) return std::nullopt;
    const BigVec step = -ldlt.solve(g);
    if (!step.allFinite()) return std::nullopt;
    xq = plus(xq, Vec(step.template head<D>()));
    xr = plus(xr, Vec(step.template tail<D>()));
    if (step.cwiseAbs().maxCoeff() < 1e-12) {
      // The corners' joint covariance at the optimum, and the sides from it.
      typename Pose::Jacobian Jq2, Jr2;
      const Pose side_c = between(xq, xr, &Jq2, &Jr2);
      const Eigen::LLT<Big> llt(normal_matrix(Jq2, Jr2));
      if (llt.info() != Eigen::Success) return std::nullopt;
      const Big S = llt.solve(Big::Identity());
      Eigen::Matrix<double, D, 2 * D> Jc;
      Jc << Jq2, Jr2;
      *iterations = it;
      return std::array<ApproxTransform<Pose>, 3>{
          ApproxTransform<Pose>{xq, symmetrized(Cov(S.template topLeftCorner<D, D>()))},
          ApproxTransform<Pose>{xr, symmetrized(Cov(S.template bottomRightCorner<D, D>()))},
          ApproxTransform<Pose>{side_c, symmetrized(Cov(Jc * S * Jc.transpose()))}};
    }
  }
  return std::nullopt;
}

}  // namespace

template <class Pose>
Expected<DeltaY<Pose>> delta_y_transform(const ApproxTransform<Pose>& A,
                                         const ApproxTransform<Pose>& B,
                                         const ApproxTransform<Pose>& C, double tol,
                                         bool consistent) {
  auto A1 = merge(A, compound(B, reverse(C)), tol);
  if (!A1) return Error{"A' = A \u2297 (B \u2295 C^R): " + A1.error().message};
  auto B1 = merge(B, compound(A, C), tol);
  if (!B1) return Error{"B' = B \u2297 (A \u2295 C): " + B1.error().message};
  auto C1 = merge(C, compound(reverse(A), B), tol);
  if (!C1) return Error{"C' = C \u2297 (A^R \u2295 B): " + C1.error().message};
  DeltaY<Pose> d;
  d.merged_a = A1.value();
  d.merged_b = B1.value();
  d.merged_c = C1.value();
  if (consistent) {
    if (auto sides = consistent_sides(A, B, C, d.merged_a.mean, d.merged_b.mean, &d.iterations)) {
      d.merged_a = (*sides)[0];
      d.merged_b = (*sides)[1];
      d.merged_c = (*sides)[2];
    }
  }
  // C' expressed in p's frame: rotated by A' (the K of compounding A' ⊕ C').
  typename Pose::Jacobian H, K;
  compose(d.merged_a.mean, d.merged_c.mean, &H, &K);
  using M = typename Pose::Covariance;
  const M Cp = K * d.merged_c.cov * K.transpose();
  auto psd = [&](const M& S) {
    Eigen::SelfAdjointEigenSolver<M> es(symmetrized(S));
    if (es.eigenvalues().minCoeff() >= 0.0) return M(symmetrized(S));
    d.clipped = true;
    return symmetrized(M(es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).asDiagonal() *
                         es.eigenvectors().transpose()));
  };
  // The half-sums: the star's arms in series reproduce each merged side.
  d.p_to_x = {Pose(), psd(0.5 * (d.merged_a.cov + d.merged_b.cov - Cp))};
  d.x_to_q = {d.merged_a.mean, psd(0.5 * (d.merged_a.cov + Cp - d.merged_b.cov))};
  d.x_to_r = {d.merged_b.mean, psd(0.5 * (d.merged_b.cov + Cp - d.merged_a.cov))};
  for (const auto* arm : {&d.p_to_x, &d.x_to_q, &d.x_to_r}) {
    if (!is_finite(*arm)) return Error{"the star's covariance overflows (not a finite number)"};
  }
  return d;
}

template <class Pose>
Expected<std::vector<int>> components_named(const std::vector<std::string>& names) {
  const std::vector<std::string> valid =
      Pose::kDof == 3 ? std::vector<std::string>{"x", "y", "theta"}
                      : std::vector<std::string>{"x", "y", "z", "rx", "ry", "rz"};
  std::vector<int> out;
  for (const auto& n : names) {
    auto it = std::find(valid.begin(), valid.end(), n == "θ" ? "theta" : n);
    if (it == valid.end()) {
      std::string list;
      for (const auto& v : valid) list += (list.empty() ? "" : ", ") + v;
      return Error{"unknown component '" + n + "' (the " + std::to_string(Pose::kDof == 3 ? 2 : 3) +
                   "-D components are " + list + ")"};
    }
    const int c = static_cast<int>(it - valid.begin());
    if (std::find(out.begin(), out.end(), c) == out.end()) out.push_back(c);
  }
  return out;
}

template <class Pose>
std::vector<AtId> ats_between(const Network<Pose>& net, FrameId from, FrameId to) {
  std::vector<std::pair<int, int>> ends;
  for (const auto& e : net.ats()) ends.push_back({e.from, e.to});
  std::vector<char> alive(ends.size(), 1);
  std::vector<AtId> keep = edges_between(net.frame_count(), ends, alive, from, to);
  std::sort(keep.begin(), keep.end());
  return keep;
}

namespace {

// Steps 1 and 2 of reduce(): the pruned network in a reducer, and what was pruned.
template <class Pose>
Expected<Reducer<Pose>> start_reduction(const Network<Pose>& net, FrameId from, FrameId to,
                                        const ReduceOptions& options,
                                        const std::shared_ptr<Expressions>& ex,
                                        Reduction<Pose>* result) {
  const int n = net.frame_count();
  if (from < 0 || from >= n || to < 0 || to >= n) return Error{"reduce: unknown frame id"};
  if (from == to) return Error{"reduce: both marked frames are '" + net.frame(from).name + "'"};
  for (int c : options.minimise)
    if (c < 0 || c >= Pose::kDof) return Error{"reduce: component index out of range"};
  const std::vector<AtId> keep = ats_between(net, from, to);
  if (keep.empty()) {
    return Error{"reduce: frames '" + net.frame(from).name + "' and '" + net.frame(to).name +
                 "' are in different components: no chain of ATs relates them"};
  }
  Reducer<Pose> red(ex, n, from, to, options,
                    options.record_steps && result ? &result->steps : nullptr);
  red.reserve(keep.size());
  std::vector<char> kept(net.at_count(), 0);
  for (AtId e : keep) kept[e] = 1;
  for (AtId e = 0; e < net.at_count(); ++e) {
    const auto& a = net.at(e);
    if (!kept[e]) {
      if (result) result->pruned.push_back(a.name);
      continue;
    }
    if (Status st = red.add(a.from, a.to, a.at, ex->leaf(a.name, e)); !st) {
      return Error{"reduce: " + st.message()};
    }
  }
  return red;
}

}  // namespace

template <class Pose>
Expected<Reduction<Pose>> reduce(const Network<Pose>& net, FrameId from, FrameId to,
                                 const ReduceOptions& options) {
  auto ex = std::make_shared<Expressions>();
  Reduction<Pose> result;
  auto started = start_reduction(net, from, to, options, ex, &result);
  if (!started) return started.error();
  Reducer<Pose>& red = started.value();
  Tally tally;
  if (Status st = finish(red, tally, options, true); !st) return Error{"reduce: " + st.message()};
  const auto& fin = red.edge(red.final_edge());
  const bool forward = fin.u == from;
  result.at = forward ? fin.at : reverse(fin.at);
  const ExprRef root = forward ? fin.expr : fin.expr.flipped();
  result.expression = ex->render(root, false);
  result.expression_ascii = ex->render(root, true);
  for (int id : ex->leaves(root)) result.used.push_back(net.at(id).name);
  result.deleted = std::move(tally.deleted);
  result.deletion_rounds = tally.rounds;
  result.series_steps = red.series_count();
  result.parallel_steps = red.parallel_count();
  result.delta_y_steps = red.delta_y_count();
  result.clipped = red.clipped_count();
  result.delta_y_one_pass = red.one_pass_count();
  result.kind = !result.deleted.empty()    ? ReductionKind::kDeletion
                : result.delta_y_steps > 0 ? ReductionKind::kDeltaY
                                           : ReductionKind::kSeriesParallel;
  return result;
}

template <class Pose>
Expected<bool> is_series_parallel(const Network<Pose>& net, FrameId from, FrameId to) {
  const ReduceOptions options;
  auto started = start_reduction(net, from, to, options, std::make_shared<Expressions>(),
                                 static_cast<Reduction<Pose>*>(nullptr));
  if (!started) return started.error();
  if (Status st = started->series_parallel(); !st) return Error{"reduce: " + st.message()};
  return started->done();
}

template <class Pose>
Expected<Chain> chain_between(const Network<Pose>& net, FrameId from, FrameId to) {
  if (from < 0 || from >= net.frame_count() || to < 0 || to >= net.frame_count()) {
    return Error{"frame id out of range"};
  }
  if (from == to) return Error{"the same frame twice"};
  const std::vector<AtId> ats = ats_between(net, from, to);
  if (ats.empty()) {
    return Error{"frames '" + net.frame(from).name + "' and '" + net.frame(to).name +
                 "' are not related by any AT"};
  }
  // A chain: every frame on it has two of these ATs, the ends one.
  std::unordered_map<FrameId, std::vector<AtId>> at_frame;
  for (AtId k : ats) {
    at_frame[net.at(k).from].push_back(k);
    at_frame[net.at(k).to].push_back(k);
  }
  for (const auto& [f, list] : at_frame) {
    const std::size_t want = f == from || f == to ? 1 : 2;
    if (list.size() != want) {
      return Error{"the ATs between '" + net.frame(from).name + "' and '" + net.frame(to).name +
                   "' are not a chain (frame '" + net.frame(f).name + "' has " +
                   std::to_string(list.size()) + " of them: parallel ATs or loops)"};
    }
  }
  Chain c;
  FrameId at = from;
  AtId previous = -1;
  while (at != to) {
    for (AtId k : at_frame[at]) {
      if (k == previous) continue;
      const bool backwards = net.at(k).to == at;
      c.ats.push_back(k);
      c.reversed.push_back(backwards);
      at = backwards ? net.at(k).from : net.at(k).to;
      previous = k;
      break;
    }
  }
  return c;
}

#define AT_INSTANTIATE(Pose)                                                          \
  template std::vector<AtId> ats_between(const Network<Pose>&, FrameId, FrameId);     \
  template Expected<Chain> chain_between(const Network<Pose>&, FrameId, FrameId);     \
  template Expected<Reduction<Pose>> reduce(const Network<Pose>&, FrameId, FrameId,   \
                                            const ReduceOptions&);                    \
  template Expected<bool> is_series_parallel(const Network<Pose>&, FrameId, FrameId); \
  template Expected<std::vector<int>> components_named<Pose>(const std::vector<std::string>&); \
  template Expected<DeltaY<Pose>> delta_y_transform(const ApproxTransform<Pose>&,     \
                                                    const ApproxTransform<Pose>&,     \
                                                    const ApproxTransform<Pose>&, double, bool);

AT_INSTANTIATE(Pose2)
AT_INSTANTIATE(Pose3)
#undef AT_INSTANTIATE

}  // namespace atnet::graph
