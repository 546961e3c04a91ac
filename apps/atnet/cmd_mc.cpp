// atnet mc and atnet compare: the paper's Section 6.3 check of first-order estimates.
#include <atomic>
#include <cmath>
#include <cstdio>
#include <memory>
#include <mutex>
#include <thread>
#include <variant>

#include "atnet/graph/options.hpp"
#include "atnet/first_order_test.hpp"
#include "atnet/gaussian.hpp"
#include "atnet/monte_carlo.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/graph/uncertainty/network_monte_carlo.hpp"
#include "atnet/graph/compare.hpp"
#include "atnet/graph/reduce/reduce.hpp"
#include "commands.hpp"
#include "reduction_report.hpp"
#include "common.hpp"
#include "svg.hpp"

namespace atnet::cli {
namespace {

using atnet::ApproxTransform;
using atnet::graph::FrameId;
using atnet::graph::Network;

using Method = atnet::graph::McAnswer;

// How many Monte Carlo draws: a number, or as many as fit in a time budget.
struct McBudget {
  std::size_t samples = 2000;
  double seconds = 0.0;  ///< > 0: the budget (then samples is only an upper bound)
  std::uint64_t seed = 1;
};

// First-order answer for (a, b) by a method; the estimate's poses are returned for warm starts.
template <class Pose>
atnet::Expected<ApproxTransform<Pose>> first_order(const Network<Pose>& net, FrameId a, FrameId b,
                                                   Method m, const SolveRequest& so,
                                                   std::vector<Pose>* poses) {
  if (m == Method::kReduce) {
    auto r = atnet::graph::reduce(net, a, b);
    if (!r) return r.error();
    return r->at;
  }
  auto e = solve(net, so);
  if (!e) return e.error();
  auto marg = atnet::graph::Marginals<Pose>::compute(net, e.value(), so.estimate);
  if (!marg) return marg.error();
  *poses = e->poses;
  return marg->relative(a, b);
}

// "monte carlo: 312/1000 draws" on a terminal, cleared at the end.
struct Progress {
  explicit Progress(bool show_) : show(show_) {}
  ~Progress() {
    if (show && shown) std::fprintf(stderr, "\r\033[K");
  }
  bool show;
  bool shown = false;
  void operator()(std::size_t done, std::size_t planned) {
    if (!show) return;
    if (planned && done % std::max<std::size_t>(1, planned / 100) != 0 && done != planned) return;
    shown = true;
    if (planned)
      std::fprintf(stderr, "\rmonte carlo: %zu/%zu draws\033[K", done, planned);
    else
      std::fprintf(stderr, "\rmonte carlo: %zu draws\033[K", done);
  }
};

// Section 6.3 through the library: redraw every AT, solve again, collect the AT of b in a.
template <class Pose>
atnet::Expected<atnet::graph::NetworkMonteCarlo<Pose>> resample(
    const Network<Pose>& net, FrameId a, FrameId b, Method m, const SolveRequest& so,
    const std::vector<Pose>& warm, const McBudget& budget) {
  atnet::graph::NetworkMonteCarloOptions o;
  o.answer = m == Method::kReduce ? atnet::graph::McAnswer::kReduce : atnet::graph::McAnswer::kGlobal;
  o.estimate = so.estimate;
  o.max_draws = budget.samples;
  o.seconds = budget.seconds;
  o.seed = budget.seed;
  Progress progress(stderr_is_terminal());
  o.on_progress = [&](std::size_t d, std::size_t n) { progress(d, n); };
  return atnet::graph::network_monte_carlo(net, a, b, o, warm);
}

// Fraction of samples inside the ellipse of probability P of the samples' own 2-D covariance.
template <class Pose>
double fraction_inside(const std::vector<Pose>& s, const ApproxTransform<Pose>& sampled, double P) {
  const Eigen::Matrix2d C = sampled.cov.template topLeftCorner<2, 2>();
  const Eigen::Vector2d mu = planar_position(sampled.mean);
  const double k2 = atnet::chi2_quantile(P, 2);
  std::size_t in = 0;
  for (const auto& p : s) in += atnet::mahalanobis_squared(planar_position(p) - mu, C) <= k2;
  return static_cast<double>(in) / s.size();
}

const char* kMcHelp =
    "usage: atnet mc FILE FROM TO [options]\n"
    "\n"
    "Monte Carlo check of a query (the paper's Section 6.3): every AT is redrawn from its own\n"
    "distribution, the network is solved again for each draw, and the AT of TO relative to FROM "
    "is\n"
    "collected. Prints the relative error of the first-order mean and covariance entries, and "
    "warns\n"
    "when the distribution is visibly non-Gaussian (the crescent of Fig. 5).\n"
    "\n"
    "options:\n"
    "  --samples N       draws (default 2000)\n"
    "  --mc-seconds T    instead: as many draws as fit in about T seconds\n"
    "  --seed S          random seed (default 1); the same seed gives the same result\n"
    "  --method M        global (default) or reduce: the first-order answer being checked\n"
    "  --svg OUT         draw the samples with the 50% and 90% ellipses (like Fig. 5)\n"
    "  --force           replace an existing --svg file\n"
    "  --degrees --json --skip-bad, and the estimator's options of 'atnet solve'\n";

const char* kCompareHelp =
    "usage: atnet compare FILE FROM TO [options]\n"
    "\n"
    "The AT of TO relative to FROM by the reducer, the global estimator, the recursive estimator\n"
    "(the file's ATs one by one in order, then a final re-linearisation) and Monte Carlo, side by\n"
    "side: means, standard deviations, and each one's difference from the global estimate\n"
    "(Mahalanobis distance of the means in the global covariance, relative covariance "
    "difference).\n"
    "\n"
    "options:\n"
    "  --mc-seconds T    Monte Carlo for about T seconds (default 3; progress on a terminal)\n"
    "  --samples N       exactly N Monte Carlo draws instead (0 skips Monte Carlo)\n"
    "  --seed S          random seed (default 1)\n"
    "  --strategy S --minimise C,... --delta-y-means M  the reducer's (see 'atnet reduce\n"
    "                    --help'); with the default strategy, every strategy that answers\n"
    "                    differently is a row, and where Delta-Y was used, the other means too\n"
    "  --calibrate       calibrate the noise models first (atnet calibrate; --groups SPEC)\n"
    "  --outliers        compare on the network without its false ATs (as 'atnet solve\n"
    "                    --outliers' finds them; listed on stderr and in JSON key outliers)\n"
    "  --degrees --json --skip-bad, and the estimator's options of 'atnet solve'\n";

// --samples N (a fixed number of draws) or --mc-seconds T (a time budget, the default of
// compare), and --seed.
bool read_budget(Args& a, McBudget& b, std::string& err) {
  if (auto n = a.number("samples")) {
    if (!(*n >= 0 && *n <= 1e8) || *n != std::floor(*n))
      return err = "--samples must be a whole number up to 1e8", false;
    b.samples = static_cast<std::size_t>(*n);
    b.seconds = 0.0;
  } else if (auto t = a.number("mc-seconds")) {
    if (!(*t > 0 && *t <= 1e6)) return err = "--mc-seconds must be a positive number of seconds", false;
    b.seconds = *t;
    b.samples = 100000000;
  }
  if (auto s = a.number("seed")) {
    if (!(*s >= 0) || *s != std::floor(*s))
      return err = "--seed must be a non-negative whole number", false;
    b.seed = static_cast<std::uint64_t>(*s);
  }
  if (!a.ok()) return err = a.error(), false;
  return true;
}

template <class Pose>
int mc(const Network<Pose>& net, const std::string& file, const std::string& from,
       const std::string& to, Method method, const SolveRequest& so, const Common& c,
       const McBudget& budget, const std::optional<std::string>& svg, bool force) {
  auto a = frame_named(net, from, file), b = frame_named(net, to, file);
  if (!a || !b) return kExitUsage;
  if (budget.seconds == 0 && budget.samples < 10) return say("--samples must be at least 10"), kExitUsage;
  std::vector<Pose> warm;
  auto fo = first_order(net, *a, *b, method, so, &warm);
  if (!fo) return say(file + ": " + fo.error().message), kExitFailed;
  auto mc_run = resample(net, *a, *b, method, so, warm, budget);
  if (!mc_run) return say(file + ": " + mc_run.error().message), kExitFailed;
  const auto& s = mc_run->samples;
  const std::size_t failures = mc_run->failed;
  const std::uint64_t seed = budget.seed;
  if (s.size() < 10) {
    return say("too few draws could be solved: " + std::to_string(s.size()) + " of " +
               atnet::graph::draws_summary(mc_run.value())),
           kExitFailed;
  }
  if (failures) say("warning: " + std::to_string(failures) + " of " + std::to_string(mc_run->draws) +
                    " draws failed to solve; the first: " + mc_run->first_failure);
  const auto check = atnet::compare_with_samples<Pose>(fo.value(), s);
  const double in50 = fraction_inside(s, check.sampled.at, 0.5);
  const double in90 = fraction_inside(s, check.sampled.at, 0.9);
  // The full-dimensional test: every component and the Mahalanobis distances' distribution.
  const auto full = atnet::test_first_order<Pose>(fo.value(), s);
  const bool non_gaussian = !full.passed();
  double worst = 0.0;
  int wi = 0, wj = 0;
  for (int i = 0; i < Pose::kDof; ++i)
    for (int j = 0; j < Pose::kDof; ++j)
      if (std::abs(check.cov_error(i, j)) > worst)
        worst = std::abs(check.cov_error(i, j)), wi = i, wj = j;
  if (svg) {
    Eigen::Vector2d lo = planar_position(s[0]), hi = lo;
    for (const auto& p : s)
      lo = lo.cwiseMin(planar_position(p)), hi = hi.cwiseMax(planar_position(p));
    const Eigen::Vector2d pad = 0.1 * (hi - lo) + Eigen::Vector2d::Constant(1e-6);
    Svg pic(lo - pad, hi + pad, 800);
    for (std::size_t k = 0; k < s.size() && k < 20000; ++k)
      pic.dot(planar_position(s[k]), 1.3, "#3465a4", 0.35);
    for (double P : {0.5, 0.9}) {
      const auto e = position_ellipse(fo.value(), P);
      pic.ellipse(e.center, e.half_major, e.half_minor, e.angle, "#cc0000", 2.0);
      const auto es = position_ellipse(check.sampled.at, P);
      pic.ellipse(es.center, es.half_major, es.half_minor, es.angle, "#4e9a06", 1.5, "6,4");
    }
    pic.dot(planar_position(fo->mean), 3.0, "#cc0000");
    pic.label(
        50, 24,
        to + " relative to " + from + ": " + std::to_string(s.size()) +
            " Monte Carlo draws; red: first-order 50% and 90% ellipses; green dashed: sampled");
    pic.scale_bar();
    if (atnet::Status st = atnet::io::write_file_atomic(*svg, pic.str(), force); !st) {
      return say(st.message() + (force ? "" : " (use --force to replace it)")), kExitUsage;
    }
  }
  if (c.json) {
    Json j;
    j.begin_object().key("file").value(file).key("from").value(from).key("to").value(to);
    j.key("method").value(atnet::graph::word(method));
    j.key("samples").value(static_cast<int>(s.size()));
    j.key("failed_draws").value(static_cast<int>(failures));
    j.key("seed").value(static_cast<double>(seed));
    j.key("first_order").begin_object();
    json_at(j, fo.value(), c.print);
    j.end_object().key("monte_carlo").begin_object();
    json_at(j, check.sampled.at, c.print);
    j.end_object();
    j.key("covariance_error").rows(check.cov_error);
    std::vector<double> me(check.mean_error_sigmas.data(),
                           check.mean_error_sigmas.data() + Pose::kDof);
    j.key("mean_error_sigmas").numbers(me);
    j.key("inside_50")
        .value(in50)
        .key("inside_90")
        .value(in90)
        .key("non_gaussian")
        .value(non_gaussian);
    atnet::tasks::json_first_order_test(j, full);
    j.end_object();
    std::printf("%s\n", j.str().c_str());
    return kExitOk;
  }
  std::string out = to + " relative to " + from + ": " + std::to_string(s.size()) +
                    " Monte Carlo draws (seed " + std::to_string(seed) + ")" +
                    (failures ? ", " + std::to_string(failures) + " draws failed to solve" : "") +
                    "\n";
  out += "first order (" + atnet::graph::word(method) + "):\n" +
         describe(fo.value(), c.print);
  out += "Monte Carlo:\n" + describe(check.sampled.at, c.print);
  out += "mean difference (first order − Monte Carlo) in sampled standard deviations:";
  for (int i = 0; i < Pose::kDof; ++i) out += " " + fmt(check.mean_error_sigmas(i), 3);
  out +=
      "\ncovariance error on the correlation scale (first order − MC)/√(C_ii C_jj), ± its standard "
      "error:\n";
  for (int i = 0; i < Pose::kDof; ++i) {
    out += "   ";
    for (int j = 0; j < Pose::kDof; ++j) {
      char buf[48];
      std::snprintf(buf, sizeof buf, " %+8.4f±%.4f", check.cov_error(i, j),
                    check.cov_error_sigma(i, j));
      out += buf;
    }
    out += "\n";
  }
  out += "worst entry (" + std::to_string(wi) + "," + std::to_string(wj) +
         "): " + fmt(100 * worst, 3) + "%\n";
  out += "samples inside the sampled 50% / 90% ellipses: " + fmt(100 * in50, 3) + "% / " +
         fmt(100 * in90, 3) + "%\n";
  out += describe_first_order_test(full);
  std::fputs(out.c_str(), stdout);
  if (non_gaussian) {
    say("warning: first order does not describe the distribution of " + to + " relative to " +
        from + ": " + full.failures.front() +
        (full.failures.size() > 1 ? " (and " + std::to_string(full.failures.size() - 1) +
                                        " more; see the report)"
                                  : ""));
  }
  return kExitOk;
}


template <class Pose>
int compare(const Network<Pose>& net, const std::string& file, const std::string& from,
            const std::string& to, const SolveRequest& so, const Common& c, const McBudget& budget,
            const ReduceArgs& ra, const OutlierReport* rejected) {
  auto a = frame_named(net, from, file), b = frame_named(net, to, file);
  if (!a || !b) return kExitUsage;
  auto ro = reduce_options<Pose>(ra);
  if (!ro) return say(ro.error().message), kExitUsage;
  auto eo = atnet::tasks::estimate_options(net, so);
  if (!eo) return say(file + ": " + eo.error().message), kExitUsage;
  atnet::graph::CompareOptions<Pose> co;
  co.estimate = eo.value();
  co.recursive = so.recursive;
  co.reduce = ro.value();
  co.trust = c.trust;
  co.solve = [&so](const Network<Pose>& n, const atnet::graph::EstimateOptions&) {
    return solve(n, so);
  };
  auto progress = recursive_progress(net);
  co.after_each = progress.step;
  co.after_global = return_freed_memory;  // (the global solve's factor: torus3D's peak 147 -> 122 MB)
  co.monte_carlo.max_draws = budget.samples;
  co.monte_carlo.seconds = budget.seconds;
  co.monte_carlo.seed = budget.seed;
  auto mc_progress = std::make_unique<Progress>(stderr_is_terminal());
  co.monte_carlo.on_progress = [&](std::size_t d, std::size_t n) { (*mc_progress)(d, n); };
  auto study = atnet::graph::compare(net, *a, *b, co);
  progress.done();
  mc_progress.reset();  // (its line cleared before anything is printed)
  if (!study) return say(file + ": " + study.error().message), kExitFailed;
  const auto& rows = study->rows;
  const auto& full = study->first_order_test;
  say_warnings(study->warnings);
  if (c.json) {
    Json j;
    atnet::tasks::json_comparison(j, file, from, to, study.value(), c.print, rejected);
    std::printf("%s\n", j.str().c_str());
    return kExitOk;
  }
  std::string out = to + " relative to " + from + "\n";
  for (const auto& e : rows) {
    const std::string note = atnet::tasks::compare_note(e);
    out += "\n" + e.method + (note.empty() ? "" : ": " + note) + "\n";
    if (!e.at) continue;
    out += describe(*e.at, c.print);
    if (e.method != "global") {
      out += "  vs global: mean differs by " + fmt(e.mahalanobis_to_global, 3) +
             " (Mahalanobis, in the global covariance); covariance differs by " +
             fmt(100 * e.covariance_relative_difference, 3) + "% (Frobenius, relative)\n";
    }
    if (e.method == "monte carlo" && full) out += describe_first_order_test(*full);
  }
  std::fputs(out.c_str(), stdout);
  return kExitOk;
}

}  // namespace

int run_mc(const std::vector<std::string>& argv) {
  Args a(argv, {"help", "json", "degrees", "skip-bad", "force"},
         with_solve_options({"samples", "mc-seconds", "seed", "method", "svg", "confidence"}));
  if (a.flag("help")) return std::fputs(kMcHelp, stdout), kExitOk;
  Common c;
  SolveRequest so;
  std::string err;
  McBudget budget;
  if (!a.ok() || !read_common(a, c, err) || !read_solve_options(a, so, err) ||
      !read_budget(a, budget, err)) {
    return usage_error(a.ok() ? err : a.error(), kMcHelp);
  }
  const auto m = atnet::graph::parse_option<atnet::graph::McAnswer>(
      "--method", a.option("method").value_or("global"));
  if (!m) return usage_error(m.error().message, kMcHelp);
  const auto& p = a.positional();
  if (p.size() != 3) return usage_error("mc needs FILE FROM TO", kMcHelp);
  auto net = load(p[0], a.flag("skip-bad"));
  if (!net) return kExitUsage;
  return std::visit(
      [&](const auto& l) {
        return mc(l.network, p[0], p[1], p[2], *m,
                  so, c, budget, a.option("svg"), a.flag("force"));
      },
      *net);
}

int run_compare(const std::vector<std::string>& argv) {
  Args a(argv, with_solve_flags({"help", "json", "degrees", "skip-bad", "verbose", "calibrate"}),
         with_reduce_options(with_outlier_options(
             with_solve_options({"samples", "mc-seconds", "seed", "confidence", "max-angle-sigma"}))));
  if (a.flag("help")) return std::fputs(kCompareHelp, stdout), kExitOk;
  Common c;
  SolveRequest so;
  ReduceArgs ra;
  std::string err;
  McBudget budget;
  budget.seconds = 3.0;  // compare's default: about three seconds of Monte Carlo
  budget.samples = 100000000;
  if (!a.ok() || !read_common(a, c, err) || !read_solve_options(a, so, err) ||
      !read_budget(a, budget, err) || !read_reduce_args(a, ra, err)) {
    return usage_error(a.ok() ? err : a.error(), kCompareHelp);
  }
  const auto& p = a.positional();
  if (p.size() != 3) return usage_error("compare needs FILE FROM TO", kCompareHelp);
  auto net = load(p[0], a.flag("skip-bad"));
  if (!net) return kExitUsage;
  return std::visit(
      [&](auto& l) {
        if (auto f = calibrate_in_place(l.network, so, p[0])) {
          say(f->message);
          return f->usage ? kExitUsage : kExitFailed;
        }
        // --outliers: every row is of the network without its false ATs (the recursive rows
        // replay that network; `atnet replay --outliers` gates online).
        std::optional<OutlierReport> rejected;
        if (so.outliers) {
          auto r = remove_outliers_in_place(l.network, so, p[0]);
          if (!r) return say(r.error().message), kExitFailed;
          rejected = std::move(r).value();
          so.recursive.gate_loop_closures = false;
        }
        return compare(l.network, p[0], p[1], p[2], so, c, budget, ra,
                       rejected ? &*rejected : nullptr);
      },
      *net);
}

}  // namespace atnet::cli
