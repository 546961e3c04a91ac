// Replaying a logged network through the recursive estimator in its order (the ATs as motions
// and measurements, the sensings through Section 6.2's procedure), as a robot would have met it.
#include <algorithm>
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

// Section 6.2 for a group of sensings of one relation (ATs, oriented from → to, or polar).
template <class Pose>
Expected<SensingOutcome> sense_group(RecursiveEstimator<Pose>& est, const Network<Pose>& net,
                                     FrameId from, FrameId to,
                                     std::span<const ApproxTransform<Pose>> ats,
                                     std::span<const PolarSensing> polar, const std::string& name,
                                     int line, double gate) {
  SensingOutcome out;
  out.name = name;
  out.line = line;
  out.polar = !polar.empty();
  out.merged = static_cast<int>(out.polar ? polar.size() : ats.size());
  if (out.merged > 1) out.name += "+" + std::to_string(out.merged - 1);
  const auto& map = est.network();
  const auto a = map.find_frame(net.frame(from).name), b = map.find_frame(net.frame(to).name);
  if (net.frame(from).field_of_view) {
    auto f = est.feasibility(*a, *b, *net.frame(from).field_of_view, 0.9);
    if (f) out.feasibility = f->feasibility;
  }
  auto r = out.polar ? est.sense_polar(*a, *b, polar, gate) : est.sense(*a, *b, ats, gate);
  if (!r) return Error{(line > 0 ? "line " + std::to_string(line) + ": " : std::string()) +
                       "sensing '" + name + "': " + r.error().message};
  out.applied = r->applied;
  out.distance_squared = r->gate.distance_squared;
  out.threshold = r->gate.threshold;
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
      std::size_t n = next_polar + 1;
      while (n < polar.size() && polar[n].after_ats <= k && polar[n].from == p.from &&
             polar[n].to == p.to)
        group.push_back({polar[n].z, polar[n].cov}), ++n;
      next_polar = n;
      if (!known[p.from] || !known[p.to]) {
        SensingOutcome o;
        o.name = p.name, o.line = p.line, o.polar = true, o.merged = static_cast<int>(group.size());
        o.note = "not used: frame '" + net.frame(known[p.from] ? p.to : p.from).name +
                 "' is not in the map yet (a range-bearing sensing cannot bring it in)";
        rep_out.sensings.push_back(o);
        continue;
      }
      auto o = sense_group<Pose>(est, net, p.from, p.to, {}, group, p.name, p.line,
                                 options.gate_probability);
      if (!o) return o.error();
      rep_out.sensings.push_back(o.value());
    }
    return {};
  };
  for (AtId k = 0; k < net.at_count(); ++k) {
    if (Status s = polar_until(k); !s) return Error{s.message()};
    const auto& first = net.at(k);
    if (first.kind == AtKind::kSensing && !done[k] && known[first.from] && known[first.to]) {
      // Sensings of one relation in a row (no range-bearing one between them) are merged
      // (Eqs. 8-10), then gated.
      std::vector<ApproxTransform<Pose>> group;
      AtId j = k;
      for (; j < net.at_count() && net.at(j).kind == AtKind::kSensing &&
             same_relation(net.at(j), first) && !polar_before(j);
           ++j) {
        const auto& e = net.at(j);
        group.push_back(e.from == first.from ? e.at : reverse(e.at));
        done[j] = 1;
      }
      auto o = sense_group<Pose>(est, net, first.from, first.to, group, {}, first.name, first.line,
                                 options.gate_probability);
      if (!o) return o.error();
      o->at = k;
      rep_out.sensings.push_back(o.value());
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
