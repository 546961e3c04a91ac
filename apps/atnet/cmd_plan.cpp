// atnet plan: how much would a proposed sensing help? (the paper's abstract question, and
// Section 6.2's planning step).
#include <cmath>
#include <cstdio>

#include "atnet/angle.hpp"
#include "atnet/gaussian.hpp"
#include "commands.hpp"
#include "common.hpp"
#include "svg.hpp"

namespace atnet::cli {
namespace {

using atnet::graph::Network;

const char* kPlanHelp =
    "usage: atnet plan FILE I J --sigma LIST [options]\n"
    "\n"
    "How much would a proposed sensing of frame J from frame I help? The file's ATs are processed\n"
    "in order by the recursive estimator (the robot's map); the proposed sensing, an AT of J\n"
    "relative to I with the given standard deviations (in I's frame), is applied to the joint\n"
    "marginal of the frames involved, without changing the map. Prints the AT of TO relative to\n"
    "FROM (default: J relative to I) before and after; with --region, the probability that TO\n"
    "lies in that region of FROM's frame (a doorway) before and after.\n"
    "\n"
    "options:\n"
    "  --sigma LIST      the sensing's standard deviations, comma-separated, angles in radians\n"
    "                    (degrees under --degrees): x,y,theta (2-D) or x,y,z,rx,ry,rz (3-D)\n"
    "  --from A --to B   the relation to plan for (default I and J)\n"
    "  --region LIST     a convex polygon x1,y1,x2,y2,... in A's frame\n"
    "  --confidence P    probability of the ellipses (default 0.9)\n"
    "  --svg OUT         draw the ellipses before and after (and the region); --force replaces\n"
    "  --degrees --skip-bad, --relinearise-threshold T --relinearise-interval N\n"
    "  --json            keys: file from to sensing before after (mean covariance sigma ellipse),\n"
    "                    region (probability_before, probability_after), warnings\n";

template <class Pose>
int plan(const Network<Pose>& net, const std::string& file, const std::vector<std::string>& names,
         const std::vector<double>& sigma, const std::optional<atnet::Polygon>& region,
         const std::optional<std::string>& svg, bool force, const SolveRequest& so,
         const Common& c) {
  constexpr int B = Pose::kDof;
  if (static_cast<int>(sigma.size()) != B) {
    return usage_error("--sigma needs " + std::to_string(B) + " values for this " +
                           (B == 3 ? "2-D" : "3-D") + " network",
                       kPlanHelp);
  }
  for (const auto& n : names)
    if (auto f = net.frame_named(n); !f) return say(file + ": " + f.error().message), kExitUsage;
  auto map = recursive_map(net, so);
  if (!map) return say(file + ": " + map.error().message), kExitFailed;
  std::vector<std::string> warnings;  // (the final re-linearisation at its iteration limit)
  if (auto w = atnet::graph::stop_warning(map->estimate())) warnings.push_back(*w);
  say_warnings(warnings);
  std::vector<atnet::graph::FrameId> ids;
  for (const auto& n : names) {
    auto f = map_frame(map.value(), n);
    if (!f) return say(file + ": " + f.error().message), kExitFailed;
    ids.push_back(*f);
  }
  typename Pose::Covariance C = Pose::Covariance::Zero();
  constexpr int kFirstAngle = B == 3 ? 2 : 3;  // θ, or rx ry rz
  for (int k = 0; k < B; ++k) {
    const double s = k >= kFirstAngle && c.print.degrees ? atnet::deg_to_rad(sigma[k]) : sigma[k];
    C(k, k) = s * s;
  }
  auto p = map->plan(ids[0], ids[1], C, ids[2], ids[3], region);
  if (!p) return say(file + ": " + p.error().message), kExitFailed;
  std::optional<std::pair<double, double>> prob;
  if (region) prob = {p->probability_before, p->probability_after};
  const atnet::Ellipse e0 = position_ellipse(p->before, c.print.confidence);
  const atnet::Ellipse e1 = position_ellipse(p->after, c.print.confidence);
  if (svg) {
    Eigen::Vector2d lo = e0.center - Eigen::Vector2d::Constant(e0.half_major);
    Eigen::Vector2d hi = e0.center + Eigen::Vector2d::Constant(e0.half_major);
    if (region)
      for (const auto& v : *region) lo = lo.cwiseMin(v), hi = hi.cwiseMax(v);
    const Eigen::Vector2d pad = 0.1 * (hi - lo) + Eigen::Vector2d::Constant(1e-6);
    Svg pic(lo - pad, hi + pad, 800);
    if (region)
      for (std::size_t k = 0; k < region->size(); ++k)
        pic.line((*region)[k], (*region)[(k + 1) % region->size()], "#4e9a06", 2.0);
    pic.ellipse(e0.center, e0.half_major, e0.half_minor, e0.angle, "#888888", 1.5, "6,4");
    pic.ellipse(e1.center, e1.half_major, e1.half_minor, e1.angle, "#cc0000", 2.0);
    pic.dot(e1.center, 3.0, "#cc0000");
    pic.label(30, 24,
              names[3] + " in " + names[2] + ": " + fmt(100 * c.print.confidence, 4) +
                  "% ellipse now (grey, dashed), after sensing " + names[1] + " from " + names[0] +
                  " (red)" + (region ? ", region (green)" : ""));
    pic.scale_bar();
    if (atnet::Status st = atnet::io::write_file_atomic(*svg, pic.str(), force); !st) {
      return say(st.message() + (force ? "" : " (use --force to replace it)")), kExitUsage;
    }
  }
  if (c.json) {
    Json j;
    j.begin_object().key("file").value(file).key("from").value(names[2]).key("to").value(names[3]);
    j.key("sensing").begin_object().key("from").value(names[0]).key("to").value(names[1]);
    j.key("sigma").numbers(sigma).end_object();
    j.key("before").begin_object();
    json_at(j, p->before, c.print);
    j.end_object().key("after").begin_object();
    json_at(j, p->after, c.print);
    j.end_object();
    if (prob) {
      j.key("region").begin_object().key("probability_before").value(prob->first);
      j.key("probability_after").value(prob->second).end_object();
    }
    json_warnings(j, warnings);
    j.end_object();
    std::printf("%s\n", j.str().c_str());
    return kExitOk;
  }
  std::string out = "proposed sensing: " + names[1] + " relative to " + names[0] + ", sigma";
  for (double s : sigma) out += " " + fmt(s, 4);
  out += "\n\n" + names[3] + " relative to " + names[2] + " now:\n" + describe(p->before, c.print);
  out += "\nafter the sensing:\n" + describe(p->after, c.print);
  const double shrink =
      1.0 - (e1.half_major * e1.half_minor) / std::max(e0.half_major * e0.half_minor, 1e-300);
  out += "\nthe " + fmt(100 * c.print.confidence, 4) + "% ellipse's area shrinks by " +
         fmt(100 * shrink, 3) + "%\n";
  if (prob) {
    out += "P(" + names[3] + " in the region) " + fmt(prob->first, 4) + " now, " +
           fmt(prob->second, 4) + " after the sensing\n";
  }
  std::fputs(out.c_str(), stdout);
  return kExitOk;
}

}  // namespace

int run_plan(const std::vector<std::string>& argv) {
  Args a(argv, {"help", "json", "degrees", "skip-bad", "force"},
         with_solve_options({"sigma", "from", "to", "region", "confidence", "svg"}));
  if (a.flag("help")) return std::fputs(kPlanHelp, stdout), kExitOk;
  Common c;
  SolveRequest so;
  std::string err;
  if (!a.ok() || !read_common(a, c, err) || !read_solve_options(a, so, err)) {
    return usage_error(a.ok() ? err : a.error(), kPlanHelp);
  }
  const auto& p = a.positional();
  if (p.size() != 3) return usage_error("plan needs FILE I J", kPlanHelp);
  const auto sig = a.numbers("sigma");
  const auto corners = a.numbers("region");
  if (!a.ok()) return usage_error(a.error(), kPlanHelp);
  if (!sig) return usage_error("plan needs --sigma", kPlanHelp);
  const std::vector<double>& sigma = *sig;
  for (double s : sigma)
    if (!(s >= 0)) return usage_error("--sigma: standard deviations must be >= 0", kPlanHelp);
  std::optional<atnet::Polygon> region;
  if (corners) {
    const std::vector<double>& v = *corners;
    if (v.size() % 2 != 0 || v.size() < 6)
      return usage_error("--region: x1,y1,x2,y2,... with at least 3 vertices", kPlanHelp);
    region.emplace();
    for (std::size_t k = 0; k < v.size(); k += 2) region->push_back({v[k], v[k + 1]});
    if (atnet::Status s = atnet::check_convex_polygon(*region); !s)
      return usage_error("--region: " + s.message(), kPlanHelp);
  }
  const std::vector<std::string> names = {p[1], p[2], a.option("from").value_or(p[1]),
                                          a.option("to").value_or(p[2])};
  auto net = load(p[0], a.flag("skip-bad"));
  if (!net) return kExitUsage;
  return std::visit(
      [&](const auto& l) {
        return plan(l.network, p[0], names, sigma, region, a.option("svg"), a.flag("force"), so, c);
      },
      *net);
}

}  // namespace atnet::cli
