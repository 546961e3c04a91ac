#include "commands.hpp"

#include <cstdio>
#include <iostream>
#include <variant>

#include "args.hpp"
#include "atnet/angle.hpp"
#include "atnet/graph/chain.hpp"
#include "atnet/graph/reduce/reduce.hpp"
#include "atnet/unscented.hpp"
#include "atnet/io/network_io.hpp"
#include "common.hpp"
#include "reduction_report.hpp"
#include "report.hpp"

namespace atnet::cli {
namespace {

using atnet::ApproxTransform;
using atnet::graph::Network;

// ---- chain ------------------------------------------------------------------------------------

const char* kChainHelp =
    "usage: atnet chain FILE FRAME0 FRAME1 ... FRAMEn [--merge AT]... [options]\n"
    "\n"
    "Compounds the ATs along a path of frames (Eqs. 1-4; an AT pointing backwards is reversed,\n"
    "Eqs. 5-7; parallel ATs between two consecutive frames are merged first), printing the AT of\n"
    "each frame relative to FRAME0. --merge then merges the result with an AT between FRAME0 and\n"
    "FRAMEn (Eqs. 8-10), e.g. the paper's Fig. 1: atnet chain data/fig1.atn W R1 R2 R3 R4 --merge "
    "S\n"
    "\n"
    "options:\n"
    "  --merge AT        merge with this AT (between FRAME0 and FRAMEn, either direction)\n"
    "  --method M        first-order (default) or unscented: the unscented transform of the\n"
    "                    compound (2n+1 evaluations; keeps the curvature first order drops,\n"
    "                    for chains with large angular errors; merges stay first order)\n"
    "  --confidence P    probability of the printed ellipses (default 0.9)\n"
    "  --degrees         print angles in degrees\n"
    "  --json            print one JSON object\n";

template <class Pose>
int chain(const Network<Pose>& net, const std::string& file, const std::vector<std::string>& path,
          const std::vector<std::string>& merges, const Common& c, bool unscented) {
  std::vector<atnet::graph::FrameId> ids;
  for (const auto& name : path) {
    auto f = frame_named(net, name, file);
    if (!f) return kExitUsage;
    ids.push_back(*f);
  }
  std::vector<atnet::graph::AtId> sensed;
  for (const auto& m : merges) {
    auto id = net.find_at(m);
    if (!id) return say(file + ": no AT named '" + m + "'"), kExitUsage;
    sensed.push_back(*id);
  }
  if (Status s = atnet::graph::check_path(net, ids, sensed); !s)
    return say(file + ": " + s.message()), kExitUsage;
  const auto method =
      unscented ? atnet::graph::ChainMethod::kUnscented : atnet::graph::ChainMethod::kFirstOrder;
  auto r = atnet::graph::compound_path(net, ids, sensed, method, c.trust);
  if (!r) return say(file + ": " + r.error().message), kExitFailed;
  std::string text;
  Json j;
  j.begin_object().key("file").value(file);
  j.key("method").value(atnet::graph::word(method)).key("steps").begin_array();
  for (std::size_t i = 0; i < r->steps.size(); ++i) {
    const auto& st = r->steps[i];
    text += path[0] + " → " + path[i + 1] + " = " + st.expression + "\n" + describe(st.at, c.print) + "\n";
    j.begin_object().key("from").value(path[0]).key("to").value(path[i + 1]);
    j.key("expression").value(st.expression);
    json_at(j, st.at, c.print);
    j.end_object();
  }
  j.end_array();
  for (const auto& m : r->merges) {
    text += m.sensed_name + " (" + path[0] + " → " + path.back() + ")\n" + describe(m.sensed, c.print) + "\n";
    text += "merged: " + path[0] + " → " + path.back() + " = " + m.expression + "\n" +
            describe(m.merged, c.print) + "\n";
  }
  say_warnings(r->warnings);
  j.key("result").begin_object().key("from").value(path.front()).key("to").value(path.back());
  j.key("expression").value(r->expression);
  json_at(j, r->at, c.print);
  j.end_object();
  json_warnings(j, r->warnings);
  j.end_object();
  std::fputs(c.json ? (j.str() + "\n").c_str() : text.c_str(), stdout);
  return kExitOk;
}

// ---- reduce -----------------------------------------------------------------------------------

const char* kReduceHelp =
    "usage: atnet reduce FILE FROM TO [options]\n"
    "\n"
    "The AT of TO relative to FROM by the paper's Section 5 procedure: ATs on no path between the\n"
    "frames are pruned, then series steps (compounding through a frame with two ATs) and parallel\n"
    "steps (merging) repeat until one AT is left. Irreducible networks (the Wheatstone bridge) use\n"
    "the Delta-Y transform, and where that cannot finish, loop-forming ATs are deleted: never a\n"
    "bridge, so frames that a chain of ATs relates always get an answer. The deletion chosen is\n"
    "the one whose result has the least variance in the --minimise components (cores of up to 60\n"
    "ATs try every candidate; larger ones delete the least certain ATs outside a most-certain\n"
    "spanning tree, 5% of the loops per round).\n"
    "\n"
    "options:\n"
    "  --strategy S      auto (default: Delta-Y, then deletion), delta-y (an error if Delta-Y\n"
    "                    cannot finish) or delete (no Delta-Y; the paper's cruder fallback)\n"
    "  --minimise C,...  components a deletion minimises (x y theta; 3-D x y z rx ry rz);\n"
    "                    default the position block\n"
    "  --delta-y-means M merged (default: the one-pass merged sides of Fig. 4) or consistent\n"
    "                    (the sides iterated until they fit together, A' + C' = B': the\n"
    "                    triangle's least squares; the same without angular error)\n"
    "  --verbose         list every step and the whole expression\n"
    "  --confidence P    probability of the printed ellipse (default 0.9)\n"
    "  --degrees         print angles in degrees\n"
    "  --skip-bad        skip bad ATs in the file (each reported) instead of failing\n"
    "  --json            print one JSON object (keys: file from to method mean covariance sigma\n"
    "                    ellipse expression expression_ascii kind strategy delta_y_means steps\n"
    "                    deleted used pruned, and with --verbose step_log)\n";

template <class Pose>
int reduce(const Network<Pose>& net, const std::string& file, const std::string& from,
           const std::string& to, const Common& c, const ReduceArgs& ra) {
  auto a = frame_named(net, from, file), b = frame_named(net, to, file);
  if (!a || !b) return kExitUsage;
  auto ro = reduce_options<Pose>(ra);
  if (!ro) return say(ro.error().message), kExitUsage;
  auto r = atnet::graph::reduce(net, *a, *b, ro.value());
  if (!r) {
    say(file + ": " + r.error().message);
    return kExitFailed;
  }
  const auto& red = r.value();
  const auto warnings = atnet::graph::answer_warnings(red.at, to + " relative to " + from, c.trust);
  say_warnings(warnings);
  if (c.json) {
    Json j;
    json_reduce_answer(j, file, from, to, red, warnings, c.print, ra.strategy, ra.consistent_delta_y,
                       ra.verbose);
    std::printf("%s\n", j.str().c_str());
    return kExitOk;
  }
  std::string s = to + " relative to " + from + " = " + shown_expression(red.expression, ra.verbose) +
                  "\n";
  s += "kind: " + atnet::graph::word(red.kind) + " (strategy " +
       atnet::graph::word(ra.strategy) +
       (ra.consistent_delta_y ? ", Delta-Y with consistent means" : "") + ")\n";
  s += "steps: " + reduction_summary(red, ra.verbose) + "\n";
  if (!red.pruned.empty())
    s += "pruned (on no path between the frames): " + std::to_string(red.pruned.size()) + " ATs\n";
  if (ra.verbose)
    for (const auto& st : red.steps) s += "  " + st + "\n";
  s += describe(red.at, c.print);
  std::fputs(s.c_str(), stdout);
  return kExitOk;
}

// ---- info -------------------------------------------------------------------------------------

const char* kInfoHelp =
    "usage: atnet info FILE [FROM TO] [--skip-bad] [--json]\n"
    "\n"
    "What the file holds: format, dimension, frames, ATs, connected components, fixed frames,\n"
    "skipped records; with FROM TO, whether the network between two frames is series-parallel.\n";

template <class Pose>
int info(const atnet::io::Loaded<Pose>& l, const std::vector<std::string>& between, bool json) {
  const auto& net = l.network;
  const auto comps = net.components();
  std::vector<int> sizes(comps.count, 0);
  for (int c : comps.of_frame) ++sizes[c];
  int with_initial = 0;
  for (const auto& f : net.frames()) with_initial += f.initial.has_value();
  std::optional<bool> sp;
  std::string kind;
  if (between.size() == 2) {
    auto a = frame_named(net, between[0], l.report.source);
    auto b = frame_named(net, between[1], l.report.source);
    if (!a || !b) return kExitUsage;
    auto r = atnet::graph::is_series_parallel(net, *a, *b);
    if (!r) {
      say(l.report.source + ": " + r.error().message);
      return kExitFailed;
    }
    sp = r.value();
    kind = "series-parallel";
    if (!*sp) {
      auto red = atnet::graph::reduce(net, *a, *b);
      if (!red) return say(l.report.source + ": " + red.error().message), kExitFailed;
      kind = atnet::graph::word(red->kind);
    }
  }
  if (json) {
    Json j;
    j.begin_object().key("file").value(l.report.source);
    j.key("format").value(atnet::graph::word(l.report.format));
    j.key("dimension").value(l.report.dimension);
    j.key("frames").value(net.frame_count()).key("ats").value(net.at_count());
    j.key("initial_estimates").value(with_initial);
    j.key("components").value(comps.count);
    j.key("fixed").begin_array();
    for (auto f : net.fixed_frames()) j.value(net.frame(f).name);
    j.end_array().key("skipped_tags").begin_object();
    for (const auto& [t, n] : l.report.skipped_tags) j.key(t).value(n);
    j.end_object().key("skipped_ats").value(static_cast<int>(l.report.skipped_ats.size()));
    if (sp) j.key("series_parallel").value(*sp).key("kind").value(kind);
    j.end_object();
    std::printf("%s\n", j.str().c_str());
    return kExitOk;
  }
  std::printf("%s: %s, %d-D\n", l.report.source.c_str(),
              atnet::graph::word(l.report.format).c_str(), l.report.dimension);
  std::printf("frames: %d (%d with initial estimates)\nATs: %d\n", net.frame_count(), with_initial,
              net.at_count());
  std::printf("components: %d", comps.count);
  if (comps.count > 1) {
    std::printf(" (sizes");
    for (int i = 0; i < comps.count && i < 10; ++i) std::printf(" %d", sizes[i]);
    std::printf("%s)", comps.count > 10 ? " ..." : "");
  }
  std::printf("\nfixed frames: %zu", net.fixed_frames().size());
  if (!net.fixed_frames().empty()) {
    std::printf(" (");
    for (std::size_t k = 0; k < net.fixed_frames().size() && k < 10; ++k)
      std::printf("%s%s", k ? " " : "", net.frame(net.fixed_frames()[k]).name.c_str());
    std::printf("%s)", net.fixed_frames().size() > 10 ? " ..." : "");
  }
  std::printf("\n");
  for (const auto& [t, n] : l.report.skipped_tags)
    std::printf("skipped records: %d %s\n", n, t.c_str());
  if (!l.report.skipped_ats.empty()) std::printf("skipped ATs: %zu\n", l.report.skipped_ats.size());
  if (sp) {
    std::printf(
        "between %s and %s: %s\n", between[0].c_str(), between[1].c_str(),
        *sp ? "series-parallel" : ("not series-parallel (the reducer needs " + kind + ")").c_str());
  }
  return kExitOk;
}

}  // namespace

int run_chain(const std::vector<std::string>& argv) {
  Args a(argv, {"help", "degrees", "json"}, {"merge", "confidence", "max-angle-sigma", "method"});
  if (a.flag("help")) return std::fputs(kChainHelp, stdout), kExitOk;
  Common c;
  std::string err;
  if (!a.ok() || !read_common(a, c, err)) return usage_error(a.ok() ? err : a.error(), kChainHelp);
  if (a.positional().size() < 3)
    return usage_error("chain needs a FILE and at least two frames", kChainHelp);
  const std::string file = a.positional()[0];
  const std::vector<std::string> path(a.positional().begin() + 1, a.positional().end());
  const auto method = atnet::graph::parse_option<atnet::graph::ChainMethod>(
      "--method", a.option("method").value_or("first-order"));
  if (!method) return usage_error(method.error().message, kChainHelp);
  auto net = load(file, false);
  if (!net) return kExitUsage;
  return std::visit(
      [&](const auto& l) {
        return chain(l.network, file, path, a.all("merge"), c,
                     *method == atnet::graph::ChainMethod::kUnscented);
      },
      *net);
}

int run_reduce(const std::vector<std::string>& argv) {
  Args a(argv, {"help", "degrees", "json", "skip-bad", "verbose"},
         with_reduce_options({"confidence", "max-angle-sigma"}));
  if (a.flag("help")) return std::fputs(kReduceHelp, stdout), kExitOk;
  Common c;
  ReduceArgs ra;
  std::string err;
  if (!a.ok() || !read_common(a, c, err) || !read_reduce_args(a, ra, err))
    return usage_error(a.ok() ? err : a.error(), kReduceHelp);
  if (a.positional().size() != 3) return usage_error("reduce needs FILE FROM TO", kReduceHelp);
  const auto& p = a.positional();
  auto net = load(p[0], a.flag("skip-bad"));
  if (!net) return kExitUsage;
  return std::visit([&](const auto& l) { return reduce(l.network, p[0], p[1], p[2], c, ra); },
                    *net);
}

int run_info(const std::vector<std::string>& argv) {
  Args a(argv, {"help", "json", "skip-bad"}, {});
  if (a.flag("help")) return std::fputs(kInfoHelp, stdout), kExitOk;
  if (!a.ok()) return usage_error(a.error(), kInfoHelp);
  const auto& p = a.positional();
  std::vector<std::string> between;
  // --between takes two values: accept "info FILE --between A B" as positionals after a marker.
  if (p.empty()) return usage_error("info needs a FILE", kInfoHelp);
  auto net = load(p[0], a.flag("skip-bad"));
  if (!net) return kExitUsage;
  if (p.size() == 3)
    between = {p[1], p[2]};
  else if (p.size() != 1)
    return usage_error("info takes FILE [FROM TO]", kInfoHelp);
  return std::visit([&](const auto& l) { return info(l, between, a.flag("json")); }, *net);
}

}  // namespace atnet::cli
