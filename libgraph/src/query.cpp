#include "atnet/graph/query.hpp"

#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/graph/reduce/reduce.hpp"
#include "atnet/unscented.hpp"

namespace atnet::graph {

namespace {

// The ATs of the answers, by the method; `out.solution_warnings` and `out.replayed` filled.
template <class Pose>
Status answer(const Network<Pose>& net, const std::vector<std::pair<FrameId, FrameId>>& pairs,
              const QueryOptions<Pose>& o, QueryResult<Pose>& out) {
  auto& answers = out.answers;
  switch (o.method) {
    case QueryMethod::kReduce:
      for (auto& a : answers) {
        auto r = reduce(net, a.from, a.to);
        if (!r) return Error{r.error().message};
        a.at = r->at;
        a.expression = r->expression;
      }
      return {};
    case QueryMethod::kUnscented:
      for (auto& a : answers) {
        auto ch = chain_between(net, a.from, a.to);
        if (!ch) {
          return Error{"the unscented method answers chains: " + ch.error().message +
                       "; use the global method (or a Monte Carlo run for the distribution)"};
        }
        std::vector<ApproxTransform<Pose>> links;
        for (std::size_t i = 0; i < ch->ats.size(); ++i) {
          const auto& e = net.at(ch->ats[i]);
          links.push_back(e.at);
          a.expression += (i ? " \u2295 " : "") + e.name + (ch->reversed[i] ? "^R" : "");
        }
        auto r = finite_or_error(unscented_compound_chain<Pose>(links, {}, ch->reversed),
                                 "compounding " + a.expression);
        if (!r) return Error{r.error().message};
        a.at = r.value();
      }
      return {};
    case QueryMethod::kRecursive: {
      auto map = replay<Pose>(net, o.recursive, o.after_each, &out.replayed);
      if (!map) return Error{map.error().message};
      if (auto r = map->relinearise(o.estimate.max_iterations); !r) return Error{r.error().message};
      for (auto& a : answers) {
        // (The map numbers its frames in log order: the pair's frames by name.)
        auto from = map_frame(map.value(), net.frame(a.from).name);
        if (!from) return Error{from.error().message};
        auto to = map_frame(map.value(), net.frame(a.to).name);
        if (!to) return Error{to.error().message};
        auto r = map->relative(*from, *to);
        if (!r) return Error{r.error().message};
        a.at = r.value();
      }
      out.solution_warnings = solution_warnings(map->network(), map->estimate(), o.trust);
      return {};
    }
    case QueryMethod::kGlobal:
      break;
  }
  auto e = o.solve ? o.solve(net, o.estimate) : estimate(net, o.estimate);
  if (!e) return Error{e.error().message};
  out.solution_warnings = solution_warnings(net, e.value(), o.trust);
  if (!net.polar_sensings().empty()) {
    out.solution_warnings.push_back(std::to_string(net.polar_sensings().size()) +
                                    " range-bearing sensings fix positions only and are not used "
                                    "by the global estimator (the recursive method uses them)");
  }
  auto m = Marginals<Pose>::compute(net, e.value(), o.estimate);
  if (!m) return Error{m.error().message};
  auto rs = m->relative(pairs);  // each frame's solves shared by all pairs
  for (std::size_t k = 0; k < rs.size(); ++k) {
    if (!rs[k]) return Error{rs[k].error().message};
    answers[k].at = rs[k].value();
  }
  return {};
}

}  // namespace

template <class Pose>
Expected<QueryResult<Pose>> query(const Network<Pose>& net,
                                  const std::vector<std::pair<FrameId, FrameId>>& pairs,
                                  const QueryOptions<Pose>& o) {
  QueryResult<Pose> out;
  for (const auto& [a, b] : pairs) {
    if (a < 0 || a >= net.frame_count() || b < 0 || b >= net.frame_count())
      return Error{"query: frame id out of range"};
    QueryAnswer<Pose> q;
    q.from = a, q.to = b;
    out.answers.push_back(std::move(q));
  }
  if (Status s = answer(net, pairs, o, out); !s) return Error{s.message()};
  for (auto& a : out.answers) {
    a.warnings = out.solution_warnings;
    const auto own = answer_warnings(a.at, net.frame(a.to).name + " relative to " + net.frame(a.from).name,
                                     o.trust);
    a.warnings.insert(a.warnings.end(), own.begin(), own.end());
  }
  return out;
}

template Expected<QueryResult<Pose2>> query(const Network<Pose2>&,
                                            const std::vector<std::pair<FrameId, FrameId>>&,
                                            const QueryOptions<Pose2>&);
template Expected<QueryResult<Pose3>> query(const Network<Pose3>&,
                                            const std::vector<std::pair<FrameId, FrameId>>&,
                                            const QueryOptions<Pose3>&);

}  // namespace atnet::graph
