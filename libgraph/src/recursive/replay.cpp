// Replaying a logged network through the recursive estimator in its order (the ATs as motions
// and measurements, the sensings through Section 6.2's procedure), as a robot would have met it.
#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include "atnet/covariance.hpp"
#include "atnet/gaussian.hpp"
#include "atnet/graph/batch/outliers.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "batch/problem.hpp"
#include "recursive/recursive_models.hpp"

namespace atnet::graph {

namespace {

// Who a sensing of a group is, for the report: its name, line and AT (−1 for a range-bearing one).
struct Who {
  std::string name;
  int line = 0;
  AtId at = -1;
};

// Section 6.2 for a group of sensings of one relation (ATs, oriented from → to, or polar): an
// outcome for each sensing its own gate rejected, and one for the others, merged, in the order
// of the log (the merged one where its first sensing was).
template <class Pose>
Expected<std::vector<SensingOutcome>> sense_group(RecursiveEstimator<Pose>& est,
                                                  const Network<Pose>& net, FrameId from,
                                                  FrameId to,
                                                  std::span<const ApproxTransform<Pose>> ats,
                                                  std::span<const PolarSensing> polar,
                                                  const std::vector<Who>& who, double gate) {
  const bool is_polar = !polar.empty();
  const auto& map = est.network();
  const auto a = map.find_frame(net.frame(from).name), b = map.find_frame(net.frame(to).name);
  std::optional<Feasibility> feasibility;
  if (net.frame(from).field_of_view) {
    auto f = est.feasibility(*a, *b, *net.frame(from).field_of_view, 0.9);
    if (f) feasibility = f->feasibility;
  }
  auto r = is_polar ? est.sense_polar(*a, *b, polar, gate) : est.sense(*a, *b, ats, gate);
  const Who& first = who.front();
  if (!r) return Error{(first.line > 0 ? "line " + std::to_string(first.line) + ": " : std::string()) +
                       "sensing '" + first.name + "': " + r.error().message};
  auto outcome = [&](const Who& w) {
    SensingOutcome o;
    o.name = w.name;
    o.line = w.line;
    o.at = w.at;
    o.polar = is_polar;
    o.feasibility = feasibility;
    return o;
  };
  std::vector<SensingOutcome> out;
  std::size_t first_kept = who.size();
  for (std::size_t k = 0; k < who.size() && first_kept == who.size(); ++k)
    if (r->each[k].accepted) first_kept = k;
  for (std::size_t k = 0; k < who.size(); ++k) {
    SensingOutcome o = outcome(who[k]);
    if (k == first_kept) {  // the ones that passed their own gates, merged
      o.merged = r->merged;
      if (o.merged > 1) o.name += "+" + std::to_string(o.merged - 1);
      o.applied = r->applied;
      o.distance_squared = r->gate.distance_squared;
      o.threshold = r->gate.threshold;
      if (!r->agreement.accepted) {  // each near the prediction, but not near each other
        o.distance_squared = r->agreement.distance_squared;
        o.threshold = r->agreement.threshold;
        char d2[64];
        std::snprintf(d2, sizeof d2, "%.4g above %.4g", o.distance_squared, o.threshold);
        o.note = "rejected with the " + std::to_string(o.merged - 1) +
                 " merged with it: they disagree with each other (χ² about their merge " + d2 +
                 "); the map is unchanged";
      }
    } else if (!r->each[k].accepted) {  // rejected on its own
      o.distance_squared = r->each[k].distance_squared;
      o.threshold = r->each[k].threshold;
    } else {
      continue;  // (merged into the first that passed)
    }
    out.push_back(o);
  }
  return out;
}

// The gate of a loop closure: the AT `k` against the map's prediction of its relation (both
// frames in the map), the two covariances summed; not applied here (the caller adds it).
template <class Pose>
Expected<SensingOutcome> gate_closure(const RecursiveEstimator<Pose>& est,
                                      const Network<Pose>& net, AtId k, double gate) {
  const auto& e = net.at(k);
  const auto& map = est.network();
  const auto a = map.find_frame(net.frame(e.from).name), b = map.find_frame(net.frame(e.to).name);
  auto pred = est.relative(*a, *b);
  const std::string where = e.line > 0 ? "line " + std::to_string(e.line) + ": " : std::string();
  if (!pred) return Error{where + "loop closure '" + e.name + "': " + pred.error().message};
  if (Status c = check_covariance(e.at.cov); !c)
    return Error{where + "loop closure '" + e.name + "': " + c.message()};
  const GateResult g = detail::gate_innovation<Pose>(minus(e.at.mean, pred->mean),
                                                      pred->cov + e.at.cov, est.linear(), gate);
  SensingOutcome out;
  out.name = e.name;
  out.line = e.line;
  out.at = k;
  out.loop_closure = true;
  out.applied = g.accepted;
  out.distance_squared = g.distance_squared;
  out.threshold = g.threshold;
  return out;
}

}  // namespace

template <class Pose>
Expected<RecursiveEstimator<Pose>> replay(
    const Network<Pose>& net, const RecursiveOptions& options,
    const std::function<void(AtId, const StepReport&, const RecursiveEstimator<Pose>&)>&
        after_each,
    ReplayReport* report) {
  if (net.frame_count() == 0) return Error{"the network is empty"};
  if (net.at_count() == 0) return Error{"the network has no ATs"};
  if (!(options.gate_probability > 0 && options.gate_probability < 1))
    return Error{"the gate probability must be in (0, 1)"};
  const auto fixed = net.fixed_frames();
  if (fixed.size() > 1) {
    return Error{"the network fixes " + std::to_string(fixed.size()) +
                 " frames; the recursive estimator has one reference frame"};
  }
  const FrameId ref = default_reference(net).front();
  RecursiveEstimator<Pose> est(options);
  est.reserve(net.frame_count(), net.at_count() + static_cast<int>(net.polar_sensings().size()));
  if (auto s = est.start(net.frame(ref).name, net.frame(ref).initial.value_or(Pose())); !s)
    return s.error();
  ReplayReport local;
  ReplayReport& rep_out = report ? *report : local;
  // ATs in file order; one between two frames not yet in the map waits until one of them is.
  std::vector<std::vector<AtId>> waiting(net.frame_count());  // at both of its frames
  // (An AT waits only on its first visit: when it is released, one of its frames is known.)
  std::vector<char> known(net.frame_count(), 0), done(net.at_count(), 0);
  known[ref] = 1;
  auto same_relation = [&](const Edge<Pose>& x, const Edge<Pose>& y) {
    return (x.from == y.from && x.to == y.to) || (x.from == y.to && x.to == y.from);
  };
  const auto& polar = net.polar_sensings();
  std::size_t next_polar = 0;
  // A range-bearing sensing not yet processed comes before the AT `k`.
  auto polar_before = [&](int k) {
    return next_polar < polar.size() && polar[next_polar].after_ats <= k;
  };
  // The range-bearing sensings placed before the AT `k` (all of them when k = at_count).
  auto polar_until = [&](int k) -> Status {
    while (polar_before(k)) {
      const PolarRecord& p = polar[next_polar];
      std::vector<PolarSensing> group = {{p.z, p.cov}};
      std::vector<Who> who = {{p.name, p.line, -1}};
      std::size_t n = next_polar + 1;
      while (n < polar.size() && polar[n].after_ats <= k && polar[n].from == p.from &&
             polar[n].to == p.to) {
        group.push_back({polar[n].z, polar[n].cov});
        who.push_back({polar[n].name, polar[n].line, -1});
        ++n;
      }
      next_polar = n;
      if (!known[p.from] || !known[p.to]) {
        SensingOutcome o;
        o.name = p.name, o.line = p.line, o.polar = true, o.merged = static_cast<int>(group.size());
        o.note = "not used: frame '" + net.frame(known[p.from] ? p.to : p.from).name +
                 "' is not in the map yet (a range-bearing sensing cannot bring it in)";
        rep_out.sensings.push_back(o);
        continue;
      }
      auto o = sense_group<Pose>(est, net, p.from, p.to, {}, group, who, options.gate_probability);
      if (!o) return o.error();
      for (auto& x : o.value()) rep_out.sensings.push_back(std::move(x));
    }
    return {};
  };
  for (AtId k = 0; k < net.at_count(); ++k) {
    if (Status s = polar_until(k); !s) return Error{s.message()};
    const auto& first = net.at(k);
    if (first.kind == AtKind::kSensing && !done[k] && known[first.from] && known[first.to]) {
      // Sensings of one relation in a row (no range-bearing one between them): each gated
      // alone, the ones that pass merged (Eqs. 8-10) and gated again.
      std::vector<ApproxTransform<Pose>> group;
      std::vector<Who> who;
      AtId j = k;
      for (; j < net.at_count() && net.at(j).kind == AtKind::kSensing &&
             same_relation(net.at(j), first) && !polar_before(j);
           ++j) {
        const auto& e = net.at(j);
        group.push_back(e.from == first.from ? e.at : reverse(e.at));
        who.push_back({e.name, e.line, j});
        done[j] = 1;
      }
      auto o = sense_group<Pose>(est, net, first.from, first.to, group, {}, who,
                                 options.gate_probability);
      if (!o) return o.error();
      for (auto& x : o.value()) rep_out.sensings.push_back(std::move(x));
      k = j - 1;
      continue;
    }
    std::vector<AtId> ready = {k};
    while (!ready.empty()) {
      const AtId j = ready.back();
      ready.pop_back();
      if (done[j]) continue;
      const auto& e = net.at(j);
      if (!known[e.from] && !known[e.to]) {
        waiting[e.from].push_back(j);
        waiting[e.to].push_back(j);
        continue;
      }
      if (options.gate_loop_closures && known[e.from] && known[e.to] &&
          e.kind != AtKind::kSensing && !(options.trust_odometry && is_odometry(net, j))) {
        auto o = gate_closure(est, net, j, options.gate_probability);
        if (!o) return o.error();
        if (!o->applied) {
          done[j] = 1;
          rep_out.sensings.push_back(o.value());
          continue;
        }
      }
      auto rep = est.add(e.name, net.frame(e.from).name, net.frame(e.to).name, e.at, e.file_noise);
      if (!rep) {
        return Error{(e.line > 0 ? "line " + std::to_string(e.line) + ": " : std::string()) +
                     rep.error().message};
      }
      done[j] = 1;
      if (e.kind == AtKind::kSensing) {
        SensingOutcome o;
        o.name = e.name, o.line = e.line, o.at = j, o.applied = true;
        o.note = "first sighting: taken as an AT (no prediction to gate it against)";
        rep_out.sensings.push_back(o);
      }
      if (after_each) after_each(j, rep.value(), est);
      for (FrameId f : {e.from, e.to}) {
        if (known[f]) continue;
        known[f] = 1;
        // Released in their file order (the stack pops the last pushed first).
        for (auto it = waiting[f].rbegin(); it != waiting[f].rend(); ++it) ready.push_back(*it);
        waiting[f].clear();
      }
    }
  }
  if (Status s = polar_until(net.at_count()); !s) return Error{s.message()};
  // Every AT was processed or is still waiting: those never reached from the reference.
  const auto pending = std::count(done.begin(), done.end(), 0);
  if (pending > 0) {
    std::vector<std::string> listed;
    for (AtId w = 0; w < net.at_count() && listed.size() < 5; ++w)
      if (!done[w]) {
        const auto& e = net.at(w);
        listed.push_back("'" + e.name + "'" +
                         (e.line > 0 ? " (line " + std::to_string(e.line) + ")" : ""));
      }
    return Error{detail::not_connected_message(static_cast<int>(pending), "AT(s) are",
                                               net.frame(ref).name, listed)};
  }
  return est;
}

template <class Pose>
Expected<FrameId> map_frame(const RecursiveEstimator<Pose>& map, const std::string& name) {
  auto f = map.network().find_frame(name);
  if (!f) return Error{"frame '" + name + "' is not reached by any AT in log order"};
  return *f;
}

#define AT_INSTANTIATE(Pose)                                                                \
  template Expected<FrameId> map_frame(const RecursiveEstimator<Pose>&, const std::string&); \
  template Expected<RecursiveEstimator<Pose>> replay(                                       \
      const Network<Pose>&, const RecursiveOptions&,                                        \
      const std::function<void(AtId, const StepReport&, const RecursiveEstimator<Pose>&)>&, \
      ReplayReport*);
AT_INSTANTIATE(Pose2)
AT_INSTANTIATE(Pose3)
#undef AT_INSTANTIATE

}  // namespace atnet::graph
