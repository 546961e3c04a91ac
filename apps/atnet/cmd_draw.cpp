// atnet plot and atnet simulate.
#include <algorithm>
#include <cmath>
#include <cstdio>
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
    "frame's position ellipse at the confidence (2-D; a top view for 3-D). The SVG goes to OUT, "
    "or\n"
    "to stdout without --svg.\n"
    "\n"
    "options:\n"
    "  --svg OUT         the picture's file (kept if it exists, unless --force)\n"
    "  --confidence P    probability of the ellipses (default 0.9)\n"
    "  --no-ellipses     skip the covariances (large logs)\n"
    "  --outliers        solve without the false ATs ('atnet solve --outliers'), drawn in red\n"
    "  --skip-bad, and the estimator's options of 'atnet solve'\n";

template <class Pose>
int plot(const Network<Pose>& net, const std::string& file, const SolveRequest& so, double P,
         bool ellipses, const std::optional<std::string>& svg, bool force,
         const OutlierReport* rejected) {
  auto e = solve(net, so);
  if (!e) return say(file + ": " + e.error().message), kExitFailed;
  std::vector<typename Pose::Covariance> cov;
  if (ellipses) {
    auto m = atnet::graph::Marginals<Pose>::compute(net, e.value(), so.estimate);
    if (!m) return say(file + ": " + m.error().message), kExitFailed;
    cov = m->all_covariances();
  }
  Eigen::Vector2d lo = planar_position(e->poses[0]), hi = lo;
  for (const auto& p : e->poses)
    lo = lo.cwiseMin(planar_position(p)), hi = hi.cwiseMax(planar_position(p));
  const Eigen::Vector2d pad = 0.05 * (hi - lo) + Eigen::Vector2d::Constant(0.5);
  Svg pic(lo - pad, hi + pad, 1000);
  // Heading ticks at 40% of the median AT length; at most ~150 ellipses, so a long log stays
  // readable.
  std::vector<double> lengths;
  for (const auto& a : net.ats())
    lengths.push_back((planar_position(e->poses[a.from]) - planar_position(e->poses[a.to])).norm());
  std::nth_element(lengths.begin(), lengths.begin() + lengths.size() / 2, lengths.end());
  const double tick = 0.4 * std::max(lengths[lengths.size() / 2], 1e-3);
  const int stride = std::max(1, net.frame_count() / 150);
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
  const bool labels = net.frame_count() <= 60;
  for (int f = 0; f < net.frame_count(); ++f) {
    const Eigen::Vector2d p = planar_position(e->poses[f]);
    const double h = heading(e->poses[f]);
    pic.line(p, p + tick * Eigen::Vector2d(std::cos(h), std::sin(h)), "#204a87", 1.2);
    pic.dot(p, net.frame_count() > 2000 ? 0.8 : 2.2, "#204a87");
    if (labels) pic.text(p, net.frame(f).name, 12);
    if (ellipses && f % stride == 0) {
      atnet::ApproxTransform<Pose> a{e->poses[f], cov[f]};
      const auto el = position_ellipse(a, P);
      if (el.half_major > 0)
        pic.ellipse(el.center, el.half_major, el.half_minor, el.angle, "#cc0000", 1.0);
    }
  }
  pic.label(50, 24,
            file + ": " + std::to_string(net.frame_count()) + " frames, " +
                std::to_string(net.at_count()) + " ATs, chi2 " + fmt(e->chi2_final, 6) +
                (rejected ? "; " + std::to_string(rejected->rejected.size()) +
                                " false ATs rejected (red)"
                          : "") +
                (ellipses ? "; " + fmt(100 * P, 3) + "% position ellipses" +
                                (stride > 1 ? " (one frame in " + std::to_string(stride) + ")" : "")
                          : "") +
                (Pose::kDof == 6 ? " (top view)" : ""));
  pic.scale_bar();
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
         with_outlier_options(with_solve_options({"svg", "confidence"})));
  if (a.flag("help")) return std::fputs(kPlotHelp, stdout), kExitOk;
  Common c;
  SolveRequest so;
  std::string err;
  if (!a.ok() || !read_common(a, c, err) || !read_solve_options(a, so, err)) {
    return usage_error(a.ok() ? err : a.error(), kPlotHelp);
  }
  if (a.positional().size() != 1) return usage_error("plot needs one FILE", kPlotHelp);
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
                    a.option("svg"), a.flag("force"), rejected ? &*rejected : nullptr);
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
