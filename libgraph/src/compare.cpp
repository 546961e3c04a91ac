#include "atnet/graph/compare.hpp"

#include <cmath>
#include <future>
#include <utility>

#include "atnet/gaussian.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/graph/options.hpp"
#include "atnet/monte_carlo.hpp"

namespace atnet::graph {

namespace {

template <class Pose>
CompareRow<Pose> row_of(std::string method, std::optional<ApproxTransform<Pose>> at,
                        std::string note) {
  CompareRow<Pose> r;
  r.method = std::move(method);
  r.at = std::move(at);
  r.note = std::move(note);
  return r;
}

template <class Pose>
struct Recursive {
  std::vector<CompareRow<Pose>> rows;
  std::vector<std::string> warnings;
};

// The recursive rows: the map after the log in file order (online), then after its final
// re-linearisation.
template <class Pose>
Recursive<Pose> recursive_rows(const Network<Pose>& net, FrameId from, FrameId to,
                               const CompareOptions<Pose>& o) {
  Recursive<Pose> out;
  auto failed = [&](const std::string& why) {
    out.rows.push_back(row_of<Pose>("recursive", std::nullopt, why));
    return out;
  };
  auto map = replay<Pose>(net, o.recursive, o.after_each);
  if (!map) return failed(map.error().message);
  auto a = map_frame(map.value(), net.frame(from).name);
  if (!a) return failed(a.error().message);
  auto b = map_frame(map.value(), net.frame(to).name);
  if (!b) return failed(b.error().message);
  auto online = map->relative(*a, *b);
  if (online) {
    out.rows.push_back(row_of<Pose>("recursive online", online.value(),
                        "ATs in file order, as a robot has it (no final re-linearisation)"));
  } else {
    out.rows.push_back(row_of<Pose>("recursive online", std::nullopt, online.error().message));
  }
  auto fin = map->relinearise(o.estimate.max_iterations);
  auto done = fin ? map->relative(*a, *b) : Expected<ApproxTransform<Pose>>(fin.error());
  const auto stop = fin ? stop_warning(map->estimate()) : std::nullopt;
  if (stop) out.warnings.push_back("recursive: " + *stop);
  if (done) {
    out.rows.push_back(row_of<Pose>("recursive", done.value(),
                        stop ? "after the final re-linearisation, which stopped at its iteration "
                               "limit: not an optimum"
                             : "after the final re-linearisation"));
  } else {
    out.rows.push_back(row_of<Pose>("recursive", std::nullopt, done.error().message));
  }
  return out;
}

// The reducer's rows: the options' strategy, and where it matters its other answers.
template <class Pose>
void reduce_rows(const Network<Pose>& net, FrameId from, FrameId to, const ReduceOptions& options,
                 std::vector<CompareRow<Pose>>& rows) {
  auto run = [&](ReduceStrategy strategy) {
    ReduceOptions o = options;
    o.strategy = strategy;
    return reduce(net, from, to, o);
  };
  auto row = [&](const std::string& method, Expected<Reduction<Pose>> r) {
    if (!r) return rows.push_back(row_of<Pose>(method, std::nullopt, r.error().message));
    auto x = row_of<Pose>(method, r->at, "");
    x.reduction = std::move(r).value();
    rows.push_back(std::move(x));
  };
  const std::string strategy = word(options.strategy);
  auto reduced = run(options.strategy);
  const bool delta_y = reduced && reduced->delta_y_steps > 0;
  const bool deleted = reduced && !reduced->deleted.empty();
  const bool series_parallel = reduced && reduced->kind == ReductionKind::kSeriesParallel;
  row("reduce (" + strategy + ")", reduced);
  if (delta_y) {  // the same strategy with the other kind of Delta-Y sides
    ReduceOptions o = options;
    o.consistent_delta_y = !o.consistent_delta_y;
    const auto means = o.consistent_delta_y ? DeltaYMeans::kConsistent : DeltaYMeans::kMerged;
    row("reduce (" + strategy + ", " + word(means) + " Delta-Y)", reduce(net, from, to, o));
  }
  if (options.strategy == ReduceStrategy::kAuto && reduced && !series_parallel) {
    // Auto used Delta-Y: deletion alone differs. Auto deleted: Delta-Y alone may or may not apply.
    if (delta_y) row("reduce (delete)", run(ReduceStrategy::kDelete));
    if (deleted) {
      auto dy = run(ReduceStrategy::kDeltaY);
      if (dy) {
        row("reduce (delta-y)", std::move(dy));
      } else {
        rows.push_back(row_of<Pose>("reduce (delta-y)", std::nullopt, "does not apply: " + dy.error().message));
      }
    }
  }
}

}  // namespace

template <class Pose>
Expected<Comparison<Pose>> compare(const Network<Pose>& net, FrameId from, FrameId to,
                                   const CompareOptions<Pose>& o) {
  if (from < 0 || from >= net.frame_count() || to < 0 || to >= net.frame_count())
    return Error{"compare: frame id out of range"};
  // The recursive replay is independent of the global and reduced answers (all only read the
  // network): it runs on a thread of its own meanwhile.
  auto recursive = std::async(std::launch::async, [&] { return recursive_rows(net, from, to, o); });
  Comparison<Pose> out;
  std::vector<Pose> warm;
  Expected<ApproxTransform<Pose>> global = Error{""};
  {
    auto e = o.solve ? o.solve(net, o.estimate) : estimate(net, o.estimate);
    if (e) {
      out.warnings = solution_warnings(net, e.value(), o.trust);
      auto marginals = Marginals<Pose>::compute(net, e.value(), o.estimate);
      global = marginals ? marginals->relative(from, to) : Expected<ApproxTransform<Pose>>(marginals.error());
      warm = e->poses;
    } else {
      global = e.error();
    }
  }
  if (!global) {
    recursive.wait();
    return global.error();
  }
  if (o.after_global) o.after_global();
  const ApproxTransform<Pose> g = global.value();
  out.rows.push_back(row_of<Pose>("global", g, ""));
  reduce_rows(net, from, to, o.reduce, out.rows);
  auto [rows, warnings] = recursive.get();
  out.rows.insert(out.rows.end(), rows.begin(), rows.end());
  out.warnings.insert(out.warnings.end(), warnings.begin(), warnings.end());
  if (o.monte_carlo.max_draws > 0) {
    NetworkMonteCarloOptions mo = o.monte_carlo;
    mo.answer = McAnswer::kGlobal;
    mo.estimate = o.estimate;
    auto r = network_monte_carlo(net, from, to, mo, warm);
    if (!r) {
      out.rows.push_back(row_of<Pose>("monte carlo", std::nullopt, r.error().message));
    } else if (r->samples.size() >= 10) {
      out.rows.push_back(row_of<Pose>("monte carlo", sample_moments<Pose>(r->samples, g.mean).at, draws_summary(*r)));
      out.monte_carlo = std::move(r).value();
    } else {
      out.rows.push_back(row_of<Pose>("monte carlo", std::nullopt,
                          "too few draws solved (" + std::to_string(r->samples.size()) +
                              "): " + draws_summary(*r)));
      out.monte_carlo = std::move(r).value();
    }
  }
  const std::string pair = net.frame(to).name + " relative to " + net.frame(from).name;
  for (auto& row : out.rows) {
    if (!row.at) continue;
    const Eigen::VectorXd d = minus(row.at->mean, g.mean);
    row.mahalanobis_to_global = std::sqrt(mahalanobis_squared(d, g.cov));
    row.covariance_relative_difference = (row.at->cov - g.cov).norm() / g.cov.norm();
    if (row.method == "monte carlo") continue;
    const auto w = answer_warnings(*row.at, pair + " (" + row.method + ")", o.trust);
    out.warnings.insert(out.warnings.end(), w.begin(), w.end());
  }
  if (out.monte_carlo && out.monte_carlo->samples.size() >= 10) {
    out.first_order_test = test_first_order<Pose>(g, out.monte_carlo->samples);
    if (!out.first_order_test->passed()) {
      out.warnings.push_back("first order does not describe the Monte Carlo sample: " +
                             out.first_order_test->failures.front());
    }
  }
  return out;
}

template Expected<Comparison<Pose2>> compare(const Network<Pose2>&, FrameId, FrameId,
                                             const CompareOptions<Pose2>&);
template Expected<Comparison<Pose3>> compare(const Network<Pose3>&, FrameId, FrameId,
                                             const CompareOptions<Pose3>&);

}  // namespace atnet::graph
