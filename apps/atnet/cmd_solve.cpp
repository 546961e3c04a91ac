// atnet solve and atnet query.
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <iterator>
#include <mutex>
#include <sstream>
#include <thread>
#include <variant>

#include "atnet/graph/query.hpp"
#include "commands.hpp"
#include "common.hpp"
#include "reduction_report.hpp"
#include "atnet/tasks/solve_file.hpp"

namespace atnet::cli {
namespace {

using atnet::graph::Estimate;
using atnet::graph::Network;

const char* kSolveHelp =
    "usage: atnet solve FILE... [options]\n"
    "\n"
    "Batch-solves logged networks (g2o, TORO or native) with the global-frame estimator: every\n"
    "frame's pose relative to the reference frame, by sparse Gauss-Newton or Levenberg-Marquardt.\n"
    "Prints one summary line per file (frames, ATs, iterations, initial and final chi2, time).\n"
    "\n"
    "options:\n"
    "  --out DIR             write the optimised network (input's format) and a JSON report per\n"
    "                        file into DIR (created if missing); existing files are kept unless\n"
    "                        --force\n"
    "  --covariances         every frame's pose and marginal covariance in the report (and in\n"
    "                        --json): key marginals, a list of {frame pose covariance}\n"
    "  --force               replace existing output files\n"
    "  --jobs N              solve N files in parallel (default 1)\n"
    "  --backend B           native (default) or ceres\n"
    "  --init I              auto (default: the chordal relaxation, or the file's poses where\n"
    "                        their chi2 is lower), file, tree, chordal or certified (the\n"
    "                        certified optimum of the isotropic problem, through SE-Sync's\n"
    "                        staircase where the chordal start's is not certified; see atnet\n"
    "                        certify)\n"
    "  --algorithm A         gn (Gauss-Newton, default) or lm (Levenberg-Marquardt)\n"
    "  --robust L            huber or cauchy (default none); --robust-scale S (default 1)\n"
    "  --outliers            find false ATs (wrong loop closures) and solve without them:\n"
    "                        graduated non-convexity with a truncated least-squares cost, then\n"
    "                        the ordinary solve of the ATs kept; each AT whose chi2 at the\n"
    "                        solution exceeds the --outlier-quantile (default 0.99) of its\n"
    "                        dimension is rejected and listed (stderr; JSON key outliers: name\n"
    "                        line from to chi2 threshold); --out writes the network without them\n"
    "  --certify             the certificate of global optimality of each answer, for the\n"
    "                        isotropic problem (see atnet certify --help; JSON key\n"
    "                        certificate: certified lambda_min suboptimality_bound seconds\n"
    "                        ...); the summary line says certified or not certified, and a\n"
    "                        failed one warns that the answer may be a local minimum\n"
    "  --isotropic           solve through the isotropic problem: each AT's information read\n"
    "                        as SE-Sync's kappa and tau (so a matrix that is not positive\n"
    "                        definite is read where its blocks are, as cubicle.g2o's), the\n"
    "                        answer the certified optimum of that problem (JSON key certificate)\n"
    "  --suspect-odometry    with --outliers: judge the odometry (ATs between consecutive\n"
    "                        frames) too; by default it is trusted\n"
    "  --outlier-noise N     with --outliers: file (default: the thresholds on the file's\n"
    "                        covariances as they are) or data (scaled by the noise the loop\n"
    "                        closures show: for logs whose covariances are far from their\n"
    "                        residuals; measured: 7-20% of the real closures go too)\n"
    "  --max-iterations N    default 100\n"
    "  --threads N           threads for the factorisation (default: the machine's cores; the\n"
    "                        answer is bitwise the same for every count)\n"
    "  --reference FRAME     the gauge (default: the file's FIX frames, else the first frame)\n"
    "  --skip-bad            skip bad ATs (each reported) instead of failing\n"
    "  --calibrate           calibrate the noise models first (atnet calibrate; --groups SPEC)\n"
    "  --json                one JSON object per file (an array for several): file frames ats\n"
    "                        iterations chi2_initial chi2_final converged stop_reason warnings\n"
    "                        seconds (outliers) (certificate) (marginals)\n"
    "Warnings (stderr and JSON): a final χ² implausible for its degrees of freedom, an iteration\n"
    "limit reached.\n";

std::atomic<int> g_interrupted{0};  // the signal that interrupted the batch, or 0
extern "C" void on_signal(int sig) { g_interrupted = sig; }

// SIGINT and SIGTERM stop a batch between files for as long as it runs; the handlers before it
// are restored after, and a program that runs the command line in-process (with handlers of its
// own) gets the interrupt passed on.
class InterruptGuard {
 public:
  InterruptGuard() {
    g_interrupted = 0;
    old_int_ = std::signal(SIGINT, on_signal);
    old_term_ = std::signal(SIGTERM, on_signal);
  }
  ~InterruptGuard() {
    std::signal(SIGINT, old_int_);
    std::signal(SIGTERM, old_term_);
    const int sig = g_interrupted;
    const auto old = sig == SIGINT ? old_int_ : old_term_;
    if (sig && old != SIG_DFL && old != SIG_IGN && old != SIG_ERR) std::raise(sig);
  }
  InterruptGuard(const InterruptGuard&) = delete;
  InterruptGuard& operator=(const InterruptGuard&) = delete;

 private:
  void (*old_int_)(int) = SIG_DFL;
  void (*old_term_)(int) = SIG_DFL;
};

const char* kQueryHelp =
    "usage: atnet query FILE FROM TO [FROM TO ...] [--pairs PAIRS] [options]\n"
    "\n"
    "The AT of TO relative to FROM, for every pair asked: mean, covariance, standard deviations\n"
    "and the P-confidence ellipse (2-D) or position ellipsoid (3-D). The network is solved once\n"
    "and every pair answered from the same marginals. --method global (default) solves the whole\n"
    "network with the global-frame estimator and takes the joint marginal of the two frames\n"
    "(cross-covariance included); --method reduce uses the series-parallel reducer;\n"
    "--method recursive processes the ATs one by one in the file's order with the recursive\n"
    "(information-form Kalman) estimator, as a robot would, then re-linearises once more;\n"
    "--method unscented, where the frames are joined by a chain of ATs, compounds it by the\n"
    "unscented transform (the curvature first order drops, for large angular errors).\n"
    "Warnings (stderr; JSON key warnings): an angular standard deviation past --max-angle-sigma,\n"
    "a final χ² implausible for its degrees of freedom, an iteration limit reached.\n"
    "\n"
    "options:\n"
    "  --pairs PAIRS         a file of 'FROM TO' lines (# comments), or - for stdin\n"
    "  --method M            global (default), reduce, recursive or unscented\n"
    "  --relinearise-threshold T  recursive: re-linearise when a frame's step exceeds T\n"
    "                        (metres or radians; default 0.1)\n"
    "  --relinearise-interval N   recursive: ... at most every N ATs (default 50), unless\n"
    "                        an AT moves its own frames past 3 T\n"
    "  --gate P              recursive: the χ² gate of the file's sensings (default 0.99);\n"
    "                        rejected ones are reported (JSON key rejected)\n"
    "  --outliers            answer from the network without its false ATs (as 'atnet solve\n"
    "                        --outliers' finds them; JSON key outliers); with --method\n"
    "                        recursive, every loop closure is gated online instead (as 'atnet\n"
    "                        replay --outliers'; JSON key rejected)\n"
    "  --max-angle-sigma A   warn past this angular standard deviation (default 8°, see README)\n"
    "  --confidence P        probability of the ellipse (default 0.9)\n"
    "  --degrees             print angles in degrees (and read --max-angle-sigma in degrees)\n"
    "  --skip-bad            skip bad ATs (each reported) instead of failing\n"
    "  --calibrate           calibrate the noise models first (atnet calibrate; --groups SPEC)\n"
    "  --json                keys: from to method mean covariance sigma ellipse (and ellipsoid)\n"
    "                        warnings; several pairs (or --pairs): a list in input order\n"
    "  and the estimator's options of 'atnet solve' (--backend --init --algorithm --robust ...)\n";

// A pair of frames to answer and where it was asked ("FILE:LINE" or "argument").
struct Pair {
  std::string from, to, where;
};

// The pairs of a --pairs file (or stdin): "FROM TO" per line, '#' comments and blank lines
// skipped. An Error names the line.
atnet::Expected<std::vector<Pair>> read_pairs(const std::string& source) {
  std::string text;
  if (source == "-") {
    text.assign(std::istreambuf_iterator<char>(std::cin), {});
  } else {
    auto t = atnet::io::read_file(source);
    if (!t) return t.error();
    text = t.value();
  }
  const std::string name = source == "-" ? "stdin" : source;
  std::vector<Pair> out;
  std::istringstream lines(text);
  int n = 0;
  for (std::string line; std::getline(lines, line);) {
    ++n;
    if (auto hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::istringstream f(line);
    std::vector<std::string> tok;
    for (std::string t; f >> t;) tok.push_back(t);
    if (tok.empty()) continue;
    if (tok.size() != 2) {
      return atnet::Error{name + ":" + std::to_string(n) + ": expected 'FROM TO', got " +
                          std::to_string(tok.size()) + " fields"};
    }
    out.push_back({tok[0], tok[1], name + ":" + std::to_string(n)});
  }
  return out;
}


template <class Pose>
std::string text_answer(const Pair& p, const std::string& method,
                        const atnet::ApproxTransform<Pose>& result, const std::string& expression,
                        const Common& c) {
  std::string s = p.to + " relative to " + p.from + " (" + method +
                  (expression.empty() ? "" : ": " + expression) + ")\n";
  s += describe(result, c.print);
  if constexpr (Pose::kDof == 6) {
    const auto el = atnet::error_ellipsoid(result.mean.t, result.cov.template topLeftCorner<3, 3>(),
                                           c.print.confidence);
    s += "  " + fmt(100 * c.print.confidence, 4) + "% position ellipsoid: half-axes " +
         fmt(el.half_axes(0), 4) + ", " + fmt(el.half_axes(1), 4) + ", " + fmt(el.half_axes(2), 4) +
         "\n";
  }
  return s;
}

template <class Pose>
int query(const Network<Pose>& net, const std::string& file, const std::vector<Pair>& pairs,
          bool as_list, atnet::graph::QueryMethod method, const SolveRequest& so, const Common& c,
          const OutlierReport* rejected) {
  using atnet::graph::QueryMethod;
  // Every pair is checked before anything is solved.
  std::vector<std::pair<atnet::graph::FrameId, atnet::graph::FrameId>> ids;
  for (const auto& p : pairs) {
    auto a = net.find_frame(p.from), b = net.find_frame(p.to);
    if (!a || !b) {
      say(p.where + ": " + file + " has no frame named '" + (a ? p.to : p.from) + "'");
      return kExitUsage;
    }
    ids.push_back({*a, *b});
  }
  atnet::graph::QueryOptions<Pose> qo;
  qo.method = method;
  qo.estimate = so.estimate;
  qo.recursive = so.recursive;
  qo.trust = c.trust;
  qo.solve = [&](const Network<Pose>& n, const atnet::graph::EstimateOptions&) { return solve(n, so); };
  auto progress = recursive_progress<Pose>(net);
  qo.after_each = progress.step;
  auto q = atnet::graph::query(net, ids, qo);
  progress.done();
  if (!q) return say(file + ": " + q.error().message), kExitFailed;
  const atnet::graph::ReplayReport& replayed = q->replayed;  // the recursive method's sensings
  if (method == QueryMethod::kRecursive) {
    for (const auto& r : rejected_sensings(replayed, so.recursive.gate_probability)) say(r);
  }
  const std::vector<std::string>& common_warnings = q->solution_warnings;
  say_warnings(common_warnings);
  const std::string name = atnet::graph::word(method);
  std::string text;
  Json j;
  if (as_list) j.begin_array();
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    const auto& ans = q->answers[k];
    say_warnings(std::vector<std::string>(
        ans.warnings.begin() + static_cast<long>(common_warnings.size()), ans.warnings.end()));
    const std::string expression =
        method == QueryMethod::kReduce ? shown_expression(ans.expression, false) : ans.expression;
    if (c.json)
      atnet::tasks::json_query_answer(j, file, pairs[k].from, pairs[k].to, name, ans.at, expression,
                                      ans.warnings, c.print,
                                      method == QueryMethod::kRecursive ? &replayed : nullptr, rejected);
    else
      text += (k ? "\n" : "") + text_answer(pairs[k], name, ans.at, expression, c);
  }
  if (as_list) j.end_array();
  std::fputs(c.json ? (j.str() + "\n").c_str() : text.c_str(), stdout);
  return kExitOk;
}

}  // namespace

int run_solve(const std::vector<std::string>& argv) {
  Args a(argv,
         with_solve_flags({"help", "json", "skip-bad", "force", "covariances", "calibrate", "certify",
                           "isotropic"}),
         with_outlier_options(with_solve_options({"out", "jobs"})));
  if (a.flag("help")) return std::fputs(kSolveHelp, stdout), kExitOk;
  SolveRequest so;
  std::string err;
  if (!a.ok() || !read_solve_options(a, so, err))
    return usage_error(a.ok() ? err : a.error(), kSolveHelp);
  int jobs = 1;
  if (auto j = a.number("jobs")) {
    if (!(*j >= 1 && *j <= 256) || *j != static_cast<int>(*j))
      return usage_error("--jobs must be a whole number from 1 to 256", kSolveHelp);
    jobs = static_cast<int>(*j);
  }
  if (!a.ok()) return usage_error(a.error(), kSolveHelp);
  const auto& files = a.positional();
  if (files.empty()) return usage_error("solve needs at least one FILE", kSolveHelp);
  const auto out_dir = a.option("out");
  const bool covariances = a.flag("covariances");
  if (covariances && !out_dir && !a.flag("json"))
    return usage_error("--covariances goes into the --out report or the --json output", kSolveHelp);
  if (out_dir) {
    if (Status s = atnet::tasks::prepare_out_dir(*out_dir); !s) return say(s.message()), kExitUsage;
  }
  atnet::tasks::SolveFileOptions fo;
  fo.solve = so;
  fo.skip_bad = a.flag("skip-bad");
  fo.out_dir = out_dir;
  fo.force = a.flag("force");
  fo.covariances = covariances;
  fo.certify = a.flag("certify");
  fo.isotropic = a.flag("isotropic");
  fo.certificate.threads = so.estimate.threads;
  const InterruptGuard interrupts;
  std::vector<atnet::tasks::Outcome> outcomes(files.size());
  std::vector<char> done(files.size(), 0);
  std::atomic<std::size_t> next{0};
  std::atomic<std::size_t> finished{0};
  std::mutex print_mutex;
  const bool bar = stderr_is_terminal() && files.size() > 1;
  auto worker = [&]() {
    while (!g_interrupted) {
      const std::size_t k = next++;
      if (k >= files.size()) return;
      outcomes[k] = atnet::tasks::solve_file(files[k], fo);
      done[k] = 1;
      const std::size_t n = ++finished;
      std::lock_guard<std::mutex> lock(print_mutex);
      if (bar) std::fprintf(stderr, "\r[%zu/%zu] %s\033[K", n, files.size(), files[k].c_str());
    }
  };
  const int workers = std::min<int>(jobs, static_cast<int>(files.size()));
  std::vector<std::thread> pool;
  if (workers <= 1) {
    worker();  // one file, or --jobs 1: no thread to start (nor its own allocator arena)
  } else {
    for (int t = 0; t < workers; ++t) pool.emplace_back(worker);
  }
  for (auto& t : pool) t.join();
  if (bar) std::fprintf(stderr, "\r\033[K");
  int code = kExitOk;
  std::vector<std::string> json;
  for (std::size_t k = 0; k < files.size(); ++k) {
    if (!done[k]) continue;
    const atnet::tasks::Outcome& o = outcomes[k];
    for (const auto& line : o.notes) say(line);
    if (o.outliers)
      for (const auto& line : outlier_lines(o.file, *o.outliers)) say(line);
    for (const auto& w : o.warnings) say("warning: " + o.file + ": " + w);
    if (!o.ok) {
      say(o.error);
      code = std::max(code, o.input_error ? kExitUsage : kExitFailed);
    } else if (!o.converged) {
      code = std::max(code, kExitFailed);
    }
    if (a.flag("json")) {
      json.push_back(atnet::tasks::json_of(o));
    } else if (o.ok) {
      const std::string rejected =
          o.outliers ? ", " + std::to_string(o.outliers->rejected.size()) + " outliers rejected"
                     : "";
      const std::string certified =
          !o.certificate ? "" : o.certificate->certified ? ", certified" : ", not certified";
      std::printf("%s: %d frames, %d ATs, %d iterations, chi2 %.6g -> %.6g, %s%s%s, %.3f s\n",
                  o.file.c_str(), o.frames, o.ats, o.iterations, o.chi2_initial, o.chi2_final,
                  o.reason.c_str(), rejected.c_str(), certified.c_str(), o.seconds);
    }
  }
  if (a.flag("json")) print_json_per_file(json);
  if (g_interrupted) {
    std::string finished_files;
    for (std::size_t k = 0; k < files.size(); ++k)
      if (done[k]) finished_files += " " + files[k];
    say("interrupted; finished:" +
        (finished_files.empty() ? std::string(" none") : finished_files));
    return 130;
  }
  return code;
}

int run_query(const std::vector<std::string>& argv) {
  Args a(argv, with_solve_flags({"help", "json", "degrees", "skip-bad", "calibrate"}),
         with_outlier_options(with_solve_options({"method", "confidence", "pairs", "max-angle-sigma"})));
  if (a.flag("help")) return std::fputs(kQueryHelp, stdout), kExitOk;
  Common c;
  SolveRequest so;
  std::string err;
  if (!a.ok() || !read_common(a, c, err) || !read_solve_options(a, so, err)) {
    return usage_error(a.ok() ? err : a.error(), kQueryHelp);
  }
  const auto chosen = atnet::graph::parse_option<atnet::graph::QueryMethod>(
      "--method", a.option("method").value_or("global"));
  if (!chosen) return usage_error(chosen.error().message, kQueryHelp);
  const atnet::graph::QueryMethod method = *chosen;
  if (method == atnet::graph::QueryMethod::kRecursive && (a.option("outlier-quantile") || a.option("outlier-noise")))
    return usage_error("--method recursive gates each loop closure online at --gate P; "
                       "--outlier-quantile and --outlier-noise are the batch search's",
                       kQueryHelp);
  const auto& p = a.positional();
  const auto pairs_file = a.option("pairs");
  if (p.empty() || p.size() % 2 != 1 || (p.size() == 1 && !pairs_file))
    return usage_error("query needs FILE and FROM TO pairs (or --pairs)", kQueryHelp);
  std::vector<Pair> pairs;
  for (std::size_t k = 1; k + 1 < p.size(); k += 2)
    pairs.push_back({p[k], p[k + 1], "argument " + std::to_string(k / 2 + 1)});
  if (pairs_file) {
    auto more = read_pairs(*pairs_file);
    if (!more) return say(more.error().message), kExitUsage;
    pairs.insert(pairs.end(), more->begin(), more->end());
    if (pairs.empty()) return say(*pairs_file + ": no pairs"), kExitUsage;
  }
  const bool as_list = pairs_file.has_value() || pairs.size() > 1;
  auto net = load(p[0], a.flag("skip-bad"));
  if (!net) return kExitUsage;
  return std::visit(
      [&](auto& l) {
        if (auto f = calibrate_in_place(l.network, so, p[0])) {
          say(f->message);
          return f->usage ? kExitUsage : kExitFailed;
        }
        std::optional<OutlierReport> rejected;
        if (so.outliers && method != atnet::graph::QueryMethod::kRecursive) {
          auto r = remove_outliers_in_place(l.network, so, p[0]);
          if (!r) return say(r.error().message), kExitFailed;
          rejected = std::move(r).value();
        }
        return query(l.network, p[0], pairs, as_list, method, so, c, rejected ? &*rejected : nullptr);
      },
      *net);
}

}  // namespace atnet::cli
