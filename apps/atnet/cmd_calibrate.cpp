// atnet calibrate: variance-component estimation of a log's noise models.
#include <cstdio>
#include <filesystem>
#include <variant>

#include "atnet/graph/uncertainty/calibrate.hpp"
#include "commands.hpp"
#include "common.hpp"

namespace atnet::cli {
namespace {

const char* kCalibrateHelp =
    "usage: atnet calibrate FILE [--groups SPEC] [--out FILE2] [options]\n"
    "\n"
    "Estimates one scale factor per group of ATs (true covariance = scale x declared) by\n"
    "variance-component estimation: at the optimum, each group's weighted squared errors\n"
    "against its redundancy (its share of the degrees of freedom), iterated until the scales\n"
    "settle; each scale with a 95% interval from the estimates' covariance (Helmert). A group\n"
    "without redundancy (a tree) is reported as not estimable. ATs whose residual fails a\n"
    "data-snooping test (a wrong loop closure) are left out of the estimate and named.\n"
    "\n"
    "options:\n"
    "  --groups SPEC         NAME=RULE;NAME=RULE;... each AT in the first group it matches\n"
    "                        (default odometry=consecutive;loop-closures=rest). Rules:\n"
    "                        consecutive (frames consecutive in file order), distance<=N,\n"
    "                        distance>=N (|i - j| of the frames' ids), tag:TAG (record tag,\n"
    "                        e.g. tag:EDGE_SE2), name:GLOB (AT names, native files),\n"
    "                        kind:sensing, kind:at, rest (all others)\n"
    "  --out FILE2           write the log with the calibrated noise (the input's format);\n"
    "                        an existing FILE2 is kept unless --force\n"
    "  --keep-outliers       do not leave out ATs that fail the data-snooping test\n"
    "  --outlier-probability P  that no correct AT is left out (default 0.999)\n"
    "  --skip-bad            skip bad ATs (each reported) instead of failing\n"
    "  --json                keys: file groups [{name rule ats redundancy estimable, then\n"
    "                        effective_dof scale ci95, or note}] chi2_before chi2_after dof\n"
    "                        iterations converged uncalibrated excluded warnings\n"
    "  and the estimator's options of 'atnet solve' (--init --reference --max-iterations ...)\n";

template <class Pose>
int calibrate_file(const atnet::io::Loaded<Pose>& l, const std::string& file, const Args& a,
                   const SolveRequest& so, double outlier_probability) {
  const auto& net = l.network;
  auto options = atnet::tasks::calibrate_options(net, so);
  if (!options) return say(file + ": " + options.error().message), kExitUsage;
  atnet::graph::CalibrateOptions co = std::move(options).value();
  co.exclude_outliers = !a.flag("keep-outliers");
  co.outlier_probability = outlier_probability;
  const bool progress = stderr_is_terminal();
  if (progress) {
    co.on_iteration = [](int it, const std::vector<double>& scales) {
      std::string s;
      for (double v : scales) s += " " + fmt(v, 4);
      std::fprintf(stderr, "\rcalibrate: iteration %d, scales%s\033[K", it, s.c_str());
    };
  }
  auto c = atnet::graph::calibrate(net, co);
  if (progress) std::fprintf(stderr, "\r\033[K");
  if (!c) {
    say(file + ": " + c.error().message);
    return kExitFailed;
  }
  if (auto out = a.option("out")) {
    std::error_code ec;
    if (std::filesystem::equivalent(file, *out, ec)) {
      say(*out + ": is the input file; refusing to overwrite it");
      return kExitUsage;
    }
    auto text = atnet::io::write_network(c->network, l.report.format);
    if (!text) {
      say(*out + ": cannot write the calibrated log: " + text.error().message);
      return kExitFailed;
    }
    if (Status s = atnet::io::write_file_atomic(*out, text.value(), a.flag("force")); !s) {
      say(s.message() + (a.flag("force") ? "" : " (use --force to replace it)"));
      return kExitUsage;
    }
  }
  std::vector<std::string> warnings;
  if (!c->converged) warnings.push_back("the scales did not settle within the iteration limit");
  if (c->exclusion_limit_reached) {
    warnings.push_back(std::to_string(c->excluded.size()) +
                       " ATs were left out as gross errors and more fail the test: the log's "
                       "errors are heavier-tailed than Gaussian, and the scales describe its core");
  }
  for (const auto& g : c->groups) {
    if (!g.estimable) warnings.push_back("group '" + g.name + "' is not estimable: " + g.note);
  }
  if (a.flag("json")) {
    Json j;
    j.begin_object().key("file").value(file).key("groups").begin_array();
    for (const auto& g : c->groups) {
      j.begin_object().key("name").value(g.name).key("rule").value(g.rule);
      j.key("ats").value(g.ats).key("redundancy").value(g.redundancy);
      j.key("estimable").value(g.estimable);
      if (!g.estimable) j.key("note").value(g.note);
      if (g.estimable) {
        j.key("effective_dof").value(g.effective_dof).key("scale").value(g.scale);
        j.key("ci95").numbers({g.ci95_low, g.ci95_high});
      }
      j.end_object();
    }
    j.end_array();
    j.key("chi2_before").value(c->chi2_before).key("chi2_after").value(c->chi2_after);
    j.key("dof").value(c->dof).key("iterations").value(c->iterations);
    j.key("converged").value(c->converged).key("uncalibrated").value(c->uncalibrated);
    j.key("excluded").begin_array();
    for (const auto& e : c->excluded) j.value(e);
    j.end_array();
    json_warnings(j, warnings);
    j.end_object();
    std::printf("%s\n", j.str().c_str());
  } else {
    std::printf("%s: %d frames, %d ATs; chi2 %s with the declared noise, %s calibrated (%d dof), "
                "%d iterations\n",
                file.c_str(), net.frame_count(), net.at_count(), fmt(c->chi2_before, 7).c_str(),
                fmt(c->chi2_after, 7).c_str(), c->dof, c->iterations);
    std::printf("  %-16s %7s %11s %10s  %s\n", "group", "ATs", "redundancy", "scale",
                "95% interval");
    for (const auto& g : c->groups) {
      if (g.estimable) {
        std::printf("  %-16s %7d %11.2f %10s  [%s, %s]\n", g.name.c_str(), g.ats, g.redundancy,
                    fmt(g.scale, 4).c_str(), fmt(g.ci95_low, 4).c_str(),
                    fmt(g.ci95_high, 4).c_str());
      } else {
        std::printf("  %-16s %7d %11.2f %10s\n", g.name.c_str(), g.ats, g.redundancy,
                    "not estimable");
      }
    }
    if (c->uncalibrated) std::printf("  %d AT(s) in no group keep their noise\n", c->uncalibrated);
    for (const auto& e : c->excluded) std::printf("  left out as a gross error: %s\n", e.c_str());
    std::printf("  (a scale above 1: the file's noise was too confident; below 1: too cautious)\n");
  }
  say_warnings(warnings);
  return c->converged ? kExitOk : kExitFailed;
}

}  // namespace

int run_calibrate(const std::vector<std::string>& argv) {
  // The estimator's options and --groups are read as solve --calibrate reads them.
  std::vector<std::string> args = argv;
  args.push_back("--calibrate");
  Args a(args, {"help", "json", "skip-bad", "force", "keep-outliers", "calibrate"},
         with_solve_options({"out", "outlier-probability"}));
  if (a.flag("help")) return std::fputs(kCalibrateHelp, stdout), kExitOk;
  SolveRequest so;
  std::string err;
  if (!a.ok() || !read_solve_options(a, so, err))
    return usage_error(a.ok() ? err : a.error(), kCalibrateHelp);
  double outlier_probability = 0.999;
  if (auto p = a.number("outlier-probability")) {
    if (!(*p > 0.0 && *p < 1.0))
      return usage_error("--outlier-probability must be in (0, 1)", kCalibrateHelp);
    outlier_probability = *p;
  }
  if (!a.ok()) return usage_error(a.error(), kCalibrateHelp);
  const auto& p = a.positional();
  if (p.size() != 1) return usage_error("calibrate needs one FILE", kCalibrateHelp);
  auto net = load(p[0], a.flag("skip-bad"));
  if (!net) return kExitUsage;
  return std::visit(
      [&](const auto& l) { return calibrate_file(l, p[0], a, so, outlier_probability); }, *net);
}

}  // namespace atnet::cli
