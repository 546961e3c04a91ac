// The reducer's entry points (reduce.hpp): the network pruned to what matters between the two
// frames, then reduced to completion — series and parallel steps, Delta-Y, and deletion as the
// last resort (the working graph: reducer.hpp; Delta-Y: delta_y.cpp).
#include "atnet/graph/reduce/reduce.hpp"

#include <algorithm>
#include <limits>
#include <memory>
#include <numeric>
#include <unordered_map>

#include "reduce/reducer.hpp"

namespace atnet::graph {

using detail::edges_between;
using detail::ExprRef;
using detail::Expressions;
using detail::Reducer;

namespace {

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
  template Expected<std::vector<int>> components_named<Pose>(const std::vector<std::string>&);

AT_INSTANTIATE(Pose2)
AT_INSTANTIATE(Pose3)
#undef AT_INSTANTIATE

}  // namespace atnet::graph
