// Internal to the reducer: the working graph of a reduction — its ATs between frame slots, each
// with its expression — and the steps on it (series, parallel, Delta-Y, deletion of one AT,
// pruning), each recorded.
#pragma once

#include <algorithm>
#include <cstdint>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <unordered_map>
#include <vector>

#include "atnet/covariance.hpp"
#include "atnet/graph/reduce/reduce.hpp"
#include "reduce/blocks.hpp"
#include "reduce/expressions.hpp"

namespace atnet::graph::detail {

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

}  // namespace atnet::graph::detail
