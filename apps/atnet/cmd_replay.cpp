// atnet replay: a log through the recursive estimator step by step, with the Section 6.2
// procedure on its sensings.
#include <algorithm>
#include <cstdio>
#include <variant>

#include "commands.hpp"
#include "common.hpp"

namespace atnet::cli {
namespace {

using atnet::graph::Network;

const char* kReplayHelp =
    "usage: atnet replay FILE [options]\n"
    "\n"
    "The file's ATs one at a time, in order, through the recursive estimator, as a robot would\n"
    "meet them, printing each step: a motion (a new frame), a measurement (between known frames),\n"
    "or a sensing (native 'sense' and 'sense_polar' records): consecutive sensings of one relation\n"
    "are merged, their feasibility is assessed where the sensor's frame has a field of view\n"
    "('fov' records), and the χ² gate decides; a rejected sensing leaves the map unchanged. Ends\n"
    "with the map's χ² before and after the final re-linearisation, and warnings (stderr; JSON\n"
    "key warnings) when that re-linearisation stopped at its limit (--max-iterations) without\n"
    "converging or the final χ² is implausible for its degrees of freedom.\n"
    "\n"
    "options:\n"
    "  --gate P              the gate's probability (default 0.99)\n"
    "  --outliers            gate every loop closure too (an AT between frames already in the\n"
    "                        map, odometry excepted): the AT against the map's prediction, the\n"
    "                        two covariances summed; a rejected one leaves the map unchanged and\n"
    "                        is listed (JSON key outliers: name line from to d2 threshold)\n"
    "  --suspect-odometry    with --outliers: gate the odometry (consecutive frames) as well\n"
    "                        (one that brings in a new frame has no prediction to be gated\n"
    "                        against: only repeated odometry is)\n"
    "  --relinearise-threshold T --relinearise-interval N   as for 'atnet query'\n"
    "  --skip-bad            skip bad ATs (each reported) instead of failing\n"
    "  --json                keys: file steps [{line kind name from to ...}] rejected outliers\n"
    "                        frames ats sensings_applied chi2_online chi2_final warnings\n";

struct Step {
  int line = 0;
  std::string kind, name, from, to, detail;
  const atnet::graph::SensingOutcome* sensing = nullptr;
};

template <class Pose>
int replay_log(const Network<Pose>& net, const std::string& file, const SolveRequest& so,
               bool json) {
  std::vector<Step> steps;
  atnet::graph::ReplayReport report;
  auto map = recursive_map(
      net, so, false, &report, [&](atnet::graph::AtId k, const atnet::graph::StepReport& r) {
        const auto& e = net.at(k);
        Step s;
        s.line = e.line;
        s.kind = r.kind == atnet::graph::StepKind::kMotion ? "motion" : "measurement";
        s.name = e.name, s.from = net.frame(e.from).name, s.to = net.frame(e.to).name;
        if (r.kind == atnet::graph::StepKind::kMotion) s.detail = "new frame";
        if (r.relinearisations) s.detail += (s.detail.empty() ? "" : "; ") + std::string("re-linearised");
        steps.push_back(s);
      });
  if (!map) return say(file + ": " + map.error().message), kExitFailed;
  for (const auto& o : report.sensings) {
    Step s;
    s.line = o.line, s.kind = o.loop_closure ? "loop closure" : "sensing", s.name = o.name;
    s.sensing = &o;
    if (o.at >= 0) s.from = net.frame(net.at(o.at).from).name, s.to = net.frame(net.at(o.at).to).name;
    steps.push_back(s);
  }
  std::stable_sort(steps.begin(), steps.end(),
                   [](const Step& a, const Step& b) { return a.line < b.line; });
  const double online = map->chi2();
  if (auto r = map->relinearise(so.estimate.max_iterations); !r)
    return say(file + ": " + r.error().message), kExitFailed;
  const double final_chi2 = map->chi2();
  // (the final re-linearisation at its iteration limit, an implausible χ²)
  const auto warnings = atnet::graph::solution_warnings(map->network(), map->estimate());
  say_warnings(warnings);
  int applied = 0, sensings = 0, closures_rejected = 0;
  for (const auto& o : report.sensings) {
    applied += o.applied && !o.loop_closure;
    sensings += !o.loop_closure;
    closures_rejected += o.loop_closure && !o.applied;
  }
  const auto rejected = rejected_sensings(report, so.recursive.gate_probability);
  if (json) {
    Json j;
    j.begin_object().key("file").value(file).key("steps").begin_array();
    for (const auto& s : steps) {
      j.begin_object().key("line").value(s.line).key("kind").value(s.kind).key("name").value(s.name);
      if (!s.sensing) {
        j.key("from").value(s.from).key("to").value(s.to).key("detail").value(s.detail);
      } else {
        const auto& o = *s.sensing;
        j.key("polar").value(o.polar).key("merged").value(o.merged).key("applied").value(o.applied);
        if (o.note.empty()) j.key("d2").value(o.distance_squared).key("threshold").value(o.threshold);
        if (!o.note.empty()) j.key("note").value(o.note);
        if (o.feasibility) {
          j.key("feasibility").begin_object().key("inside").value(o.feasibility->inside);
          j.key("probability").value(o.feasibility->probability).end_object();
        }
      }
      j.end_object();
    }
    j.end_array();
    json_rejected(j, report);
    // --outliers: the loop closures the gate kept out (the batch solve's key, with the gate's d²).
    j.key("outliers").begin_array();
    for (const auto& o : report.sensings) {
      if (!o.loop_closure || o.applied) continue;
      const auto& e = net.at(o.at);
      j.begin_object().key("name").value(o.name).key("line").value(o.line);
      j.key("from").value(net.frame(e.from).name).key("to").value(net.frame(e.to).name);
      j.key("d2").value(o.distance_squared).key("threshold").value(o.threshold).end_object();
    }
    j.end_array();
    j.key("frames").value(map->network().frame_count()).key("ats").value(map->network().at_count());
    j.key("sensings_applied").value(applied);
    j.key("chi2_online").value(online).key("chi2_final").value(final_chi2);
    json_warnings(j, warnings);
    j.end_object();
    std::printf("%s\n", j.str().c_str());
    return kExitOk;
  }
  std::string out;
  for (const auto& s : steps) {
    out += "line " + std::to_string(s.line) + ": ";
    if (!s.sensing) {
      out += s.kind + " " + s.name + " (" + s.from + " -> " + s.to + ")" +
             (s.detail.empty() ? "" : ": " + s.detail) + "\n";
      continue;
    }
    const auto& o = *s.sensing;
    out += std::string(o.polar ? "range-bearing sensing " : o.loop_closure ? "loop closure " : "sensing ") + o.name;
    if (o.loop_closure) out += " (" + s.from + " -> " + s.to + ")";
    if (o.merged > 1) out += " (" + std::to_string(o.merged) + " merged)";
    if (!o.note.empty()) {
      out += ": " + o.note;
    } else {
      out += o.applied ? ": accepted" : ": REJECTED";
      out += ", d² " + fmt(o.distance_squared, 4) + (o.applied ? " <= " : " > ") +
             fmt(o.threshold, 4);
    }
    if (o.feasibility) {
      out += "; feasible: " + std::string(o.feasibility->inside ? "yes" : "no") + " (P in view " +
             fmt(o.feasibility->probability, 3) + ")";
    }
    out += "\n";
  }
  out += file + ": " + std::to_string(map->network().frame_count()) + " frames, " +
         std::to_string(map->network().at_count()) + " ATs in the map, " + std::to_string(applied) +
         " of " + std::to_string(sensings) + " sensings applied" +
         (so.outliers ? ", " + std::to_string(closures_rejected) + " loop closures rejected" : "") +
         "; chi2 " +
         fmt(online, 7) + " online, " + fmt(final_chi2, 7) + " after the final re-linearisation\n";
  std::fputs(out.c_str(), stdout);
  for (const auto& r : rejected) say(r);
  return kExitOk;
}

}  // namespace

int run_replay(const std::vector<std::string>& argv) {
  Args a(argv, with_solve_flags({"help", "json", "skip-bad"}), with_solve_options({}));
  if (a.flag("help")) return std::fputs(kReplayHelp, stdout), kExitOk;
  SolveRequest so;
  std::string err;
  if (!a.ok() || !read_solve_options(a, so, err))
    return usage_error(a.ok() ? err : a.error(), kReplayHelp);
  if (a.positional().size() != 1) return usage_error("replay needs one FILE", kReplayHelp);
  const std::string file = a.positional()[0];
  auto net = load(file, a.flag("skip-bad"));
  if (!net) return kExitUsage;
  return std::visit([&](const auto& l) { return replay_log(l.network, file, so, a.flag("json")); },
                    *net);
}

}  // namespace atnet::cli
