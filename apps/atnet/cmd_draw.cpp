// atnet plot and atnet simulate.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <numbers>
#include <unordered_map>
#include <variant>

#include "atnet/monte_carlo.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/graph/network/simulate.hpp"
#include "commands.hpp"
#include "common.hpp"
#include "svg.hpp"

namespace atnet::cli {
namespace {

using atnet::graph::Network;

double heading(const atnet::Pose2& p) { return p.theta(); }
double heading(const atnet::Pose3& p) {
  const Eigen::Vector3d x = p.q * Eigen::Vector3d::UnitX();
  return std::atan2(x.y(), x.x());
}

const char* kPlotHelp =
    "usage: atnet plot FILE [--svg OUT] [options]\n"
    "\n"
    "Draws the network to scale after solving it: frames (with their headings), ATs, and each\n"
    "frame's position uncertainty (2-D; a top view for 3-D): every frame coloured by the half\n"
    "major axis of its position ellipse at the confidence (a colour bar from 0 to the largest),\n"
    "and the ellipses of at most ~60 frames, scaled together so that they stay on the page (the\n"
    "picture says by how much). The SVG goes to OUT, or to stdout without --svg.\n"
    "\n"
    "options:\n"
    "  --svg OUT         the picture's file (kept if it exists, unless --force)\n"
    "  --confidence P    probability of the ellipses (default 0.9)\n"
    "  --no-ellipses     skip the covariances (large logs)\n"
    "  --relative-to F   each frame's uncertainty relative to frame F (default: its global\n"
    "                    marginal, relative to the solve's reference)\n"
    "  --ellipse-scale S draw the ellipses S times their size (default: the largest spans a\n"
    "                    twentieth of the picture, never enlarged; 1: true size)\n"
    "  --outliers        solve without the false ATs ('atnet solve --outliers'), drawn in red\n"
    "  --skip-bad, and the estimator's options of 'atnet solve'\n";

// Each frame's position uncertainty for the picture: the P-ellipse of its position, relative to
// `relative_to` (in that frame's axes, turned into the world's for drawing) or, when none, its
// global marginal (relative to the solve's reference).
template <class Pose>
atnet::Expected<std::vector<atnet::Ellipse>> frame_ellipses(const Network<Pose>& net,
                                                            const atnet::graph::Estimate<Pose>& e,
                                                            const atnet::graph::Marginals<Pose>& m,
                                                            std::optional<atnet::graph::FrameId> relative_to,
                                                            double P) {
  std::vector<atnet::Ellipse> out(net.frame_count());
  if (!relative_to) {
    const auto& cov = m.all_covariances();
    for (int f = 0; f < net.frame_count(); ++f)
      out[f] = position_ellipse(atnet::ApproxTransform<Pose>{e.poses[f], cov[f]}, P);
    return out;
  }
  std::vector<std::pair<atnet::graph::FrameId, atnet::graph::FrameId>> pairs;
  for (int f = 0; f < net.frame_count(); ++f) pairs.push_back({*relative_to, f});
  auto rs = m.relative(pairs);
  const double turn = heading(e.poses[*relative_to]);
  for (int f = 0; f < net.frame_count(); ++f) {
    if (!rs[f]) {
      if (net.connected(*relative_to, f)) return rs[f].error();
      out[f].half_major = out[f].half_minor = std::numeric_limits<double>::quiet_NaN();
      continue;
    }
    atnet::Ellipse el = position_ellipse(rs[f].value(), P);
    el.center = planar_position(e.poses[f]);
    el.angle += turn;
    out[f] = el;
  }
  return out;
}

template <class Pose>
int plot(const Network<Pose>& net, const std::string& file, const SolveRequest& so, double P,
         bool ellipses, const std::optional<std::string>& relative_name,
         std::optional<double> ellipse_scale, const std::optional<std::string>& svg, bool force,
         const OutlierReport* rejected) {
  std::optional<atnet::graph::FrameId> relative_to;
  if (relative_name) {
    relative_to = frame_named(net, *relative_name, file);
    if (!relative_to) return kExitUsage;
  }
  auto e = solve(net, so);
  if (!e) return say(file + ": " + e.error().message), kExitFailed;
  std::vector<atnet::Ellipse> els;
  if (ellipses) {
    auto m = atnet::graph::Marginals<Pose>::compute(net, e.value(), so.estimate);
    if (!m) return say(file + ": " + m.error().message), kExitFailed;
    auto fe = frame_ellipses(net, e.value(), m.value(), relative_to, P);
    if (!fe) return say(file + ": " + fe.error().message), kExitFailed;
    els = std::move(fe).value();
  }
  Eigen::Vector2d lo = planar_position(e->poses[0]), hi = lo;
  for (const auto& p : e->poses)
    lo = lo.cwiseMin(planar_position(p)), hi = hi.cwiseMax(planar_position(p));
  const Eigen::Vector2d pad = 0.05 * (hi - lo) + Eigen::Vector2d::Constant(0.5);
  Svg pic(lo - pad, hi + pad, 1000);
  // Heading ticks at 40% of the median AT length.
  std::vector<double> lengths;
  for (const auto& a : net.ats())
    lengths.push_back((planar_position(e->poses[a.from]) - planar_position(e->poses[a.to])).norm());
  std::nth_element(lengths.begin(), lengths.begin() + lengths.size() / 2, lengths.end());
  const double tick = 0.4 * std::max(lengths[lengths.size() / 2], 1e-3);
  for (const auto& a : net.ats()) {
    const bool odometry = std::abs(a.to - a.from) == 1;
    pic.line(planar_position(e->poses[a.from]), planar_position(e->poses[a.to]),
             odometry ? "#555" : "#e9b96e", odometry ? 1.0 : 0.7, odometry ? 0.9 : 0.6);
  }
  // --outliers: the rejected ATs in red (drawn at the solution without them).
  if (rejected) {
    for (const auto& o : rejected->rejected) {
      auto a = net.find_frame(o.from), b = net.find_frame(o.to);
      if (a && b)
        pic.line(planar_position(e->poses[*a]), planar_position(e->poses[*b]), "#ef2929", 1.2, 0.9);
    }
  }
  // Every frame's uncertainty as its colour (the half major axis of its ellipse, from 0 to the
  // largest); the ellipses themselves, in their frames' colours, for at most ~60 frames, all
  // scaled by one factor so that the largest spans a twentieth of the picture (or as asked).
  double rmax = 0.0;
  for (const auto& el : els)
    if (el.half_major > rmax) rmax = el.half_major;
  const bool coloured = rmax > 0;
  const auto level = [&](double r) { return r > 0 ? r / rmax : 0.0; };
  const int stride = std::max(1, net.frame_count() / 60);
  double scale = ellipse_scale.value_or(1.0);
  if (!ellipse_scale && coloured) scale = std::min(1.0, pic.world_width() / 20.0 / rmax);
  const bool labels = net.frame_count() <= 60;
  for (int f = 0; f < net.frame_count(); ++f) {
    const Eigen::Vector2d p = planar_position(e->poses[f]);
    const double h = heading(e->poses[f]);
    const std::string colour = coloured && els[f].half_major >= 0 ? Svg::colour(level(els[f].half_major)) : "#204a87";
    pic.line(p, p + tick * Eigen::Vector2d(std::cos(h), std::sin(h)), "#204a87", 1.2);
    pic.dot(p, net.frame_count() > 2000 ? 1.2 : 2.6, colour);
    if (labels) pic.text(p, net.frame(f).name, 12);
    if (ellipses && f % stride == 0 && els[f].half_major > 0)
      pic.ellipse(p, scale * els[f].half_major, scale * els[f].half_minor, els[f].angle, colour, 1.4);
  }
  const std::string name = std::filesystem::path(file).filename().string();
  const std::string against = relative_to ? "relative to frame " + net.frame(*relative_to).name : "";
  pic.label(50, 24,
            name + ": " + std::to_string(net.frame_count()) + " frames, " +
                std::to_string(net.at_count()) + " ATs, chi2 " + fmt(e->chi2_final, 6) +
                (rejected ? "; " + std::to_string(rejected->rejected.size()) +
                                " false ATs rejected (red)"
                          : "") +
                (Pose::kDof == 6 ? " (top view)" : ""));
  if (ellipses) {
    pic.label(50, 42,
              fmt(100 * P, 3) + "% position ellipses" + (against.empty() ? "" : " " + against) +
                  (stride > 1 ? ", one frame in " + std::to_string(stride) : "") +
                  (scale != 1.0 ? ", drawn \u00d7" + fmt(scale, 3) + " their size" : "") +
                  "; frames coloured by their ellipse's half major axis",
              12);
  }
  pic.scale_bar();
  if (coloured) pic.colour_bar("0", fmt(rmax, 3) + " m", "half major axis");
  if (!svg) {
    std::fputs(pic.str().c_str(), stdout);
    return kExitOk;
  }
  if (atnet::Status st = atnet::io::write_file_atomic(*svg, pic.str(), force); !st) {
    return say(st.message() + (force ? "" : " (use --force to replace it)")), kExitUsage;
  }
  std::fprintf(stderr, "atnet: wrote %s\n", svg->c_str());
  return kExitOk;
}

const char* kSimulateHelp =
    "usage: atnet simulate --poses N --out FILE [options]\n"
    "\n"
    "Writes a synthetic Manhattan-world log (g2o, 2-D): a robot on a unit grid moves forward and\n"
    "turns by 90 degrees at random; odometry ATs between consecutive poses and loop closures when\n"
    "it revisits a place, all measured with the given noise. The vertices hold the dead-reckoning\n"
    "estimate. The ground truth (true poses, exact measurements) goes to FILE.truth.g2o.\n"
    "\n"
    "options:\n"
    "  --poses N             number of poses (1 to 10000000)\n"
    "  --out FILE            the log (kept if it exists, unless --force)\n"
    "  --seed S              random seed (default 1)\n"
    "  --loop-closures R     probability of a loop closure at each revisit (default 0.5)\n"
    "  --noise SX,SY,STH     standard deviations of each AT: metres and radians (default\n"
    "                        0.05,0.05,0.01)\n"
    "  --force               replace existing files\n";

}  // namespace

int run_plot(const std::vector<std::string>& argv) {
  Args a(argv, with_solve_flags({"help", "skip-bad", "force", "no-ellipses"}),
         with_outlier_options(with_solve_options({"svg", "confidence", "relative-to", "ellipse-scale"})));
  if (a.flag("help")) return std::fputs(kPlotHelp, stdout), kExitOk;
  Common c;
  SolveRequest so;
  std::string err;
  if (!a.ok() || !read_common(a, c, err) || !read_solve_options(a, so, err)) {
    return usage_error(a.ok() ? err : a.error(), kPlotHelp);
  }
  if (a.positional().size() != 1) return usage_error("plot needs one FILE", kPlotHelp);
  std::optional<double> ellipse_scale;
  if (auto t = a.option("ellipse-scale")) {
    auto v = atnet::graph::parse_number_option("--ellipse-scale", *t);
    if (!v) return usage_error(v.error().message, kPlotHelp);
    if (!(*v > 0)) return usage_error("--ellipse-scale must be positive, not " + *t, kPlotHelp);
    ellipse_scale = *v;
  }
  auto net = load(a.positional()[0], a.flag("skip-bad"));
  if (!net) return kExitUsage;
  return std::visit(
      [&](auto& l) {
        std::optional<OutlierReport> rejected;
        if (so.outliers) {
          auto r = remove_outliers_in_place(l.network, so, a.positional()[0]);
          if (!r) return say(r.error().message), kExitFailed;
          rejected = std::move(r).value();
        }
        return plot(l.network, a.positional()[0], so, c.print.confidence, !a.flag("no-ellipses"),
                    a.option("relative-to"), ellipse_scale, a.option("svg"), a.flag("force"),
                    rejected ? &*rejected : nullptr);
      },
      *net);
}

int run_simulate(const std::vector<std::string>& argv) {
  Args a(argv, {"help", "force"}, {"poses", "out", "seed", "loop-closures", "noise"});
  if (a.flag("help")) return std::fputs(kSimulateHelp, stdout), kExitOk;
  if (!a.ok()) return usage_error(a.error(), kSimulateHelp);
  if (!a.positional().empty())
    return usage_error("simulate takes no positional arguments", kSimulateHelp);
  const auto poses = a.number("poses");
  const auto out = a.option("out");
  const double seed = a.number("seed").value_or(1.0);
  const double rate = a.number("loop-closures").value_or(0.5);
  if (!a.ok()) return usage_error(a.error(), kSimulateHelp);
  if (!poses || !(*poses >= 1 && *poses <= 1e7) || *poses != std::floor(*poses)) {
    return usage_error("--poses N is required: a whole number from 1 to 10000000", kSimulateHelp);
  }
  if (!out) return usage_error("--out FILE is required", kSimulateHelp);
  if (!(rate >= 0 && rate <= 1))
    return usage_error("--loop-closures must be a probability in [0, 1]", kSimulateHelp);
  if (!(seed >= 0) || seed != std::floor(seed))
    return usage_error("--seed must be a non-negative whole number", kSimulateHelp);
  Eigen::Vector3d sigma(0.05, 0.05, 0.01);
  if (auto v = a.numbers("noise")) {
    if (v->size() != 3 || !((*v)[0] > 0 && (*v)[1] > 0 && (*v)[2] > 0))
      return usage_error("--noise must be three positive numbers SX,SY,STH", kSimulateHelp);
    sigma = {(*v)[0], (*v)[1], (*v)[2]};
  } else if (!a.ok()) {
    return usage_error("--noise must be three positive numbers SX,SY,STH", kSimulateHelp);
  }
  atnet::graph::ManhattanOptions mo;
  mo.poses = static_cast<int>(*poses);
  mo.seed = static_cast<std::uint64_t>(seed);
  mo.loop_closure_probability = rate;
  mo.sigma = sigma;
  auto world = atnet::graph::manhattan_world(mo);
  if (!world) return say(world.error().message), kExitUsage;
  const auto& noisy = world->network;
  const int n = mo.poses, closures = world->loop_closures;
  auto text = atnet::io::write_network(noisy, atnet::io::Format::kG2o);
  auto truth_text = atnet::io::write_network(world->truth, atnet::io::Format::kG2o);
  if (!text || !truth_text) return say("cannot write the log"), kExitFailed;
  std::string truth_path = *out;
  if (truth_path.size() > 4 && truth_path.substr(truth_path.size() - 4) == ".g2o")
    truth_path.resize(truth_path.size() - 4);
  truth_path += ".truth.g2o";
  for (const auto& [path, content] :
       {std::pair{*out, text.value()}, std::pair{truth_path, truth_text.value()}}) {
    if (atnet::Status s = atnet::io::write_file_atomic(path, content, a.flag("force")); !s) {
      return say(s.message() + (a.flag("force") ? "" : " (use --force to replace it)")), kExitUsage;
    }
  }
  std::printf("%s: %d poses, %d ATs (%d loop closures); ground truth in %s\n", out->c_str(), n,
              noisy.at_count(), closures, truth_path.c_str());
  return kExitOk;
}

}  // namespace atnet::cli
