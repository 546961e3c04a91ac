#include "common.hpp"

#include "atnet/angle.hpp"

#include <unistd.h>
#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <cstdio>
#include <memory>
#include <variant>

#if ATNET_HAVE_CERES
#include "atnet/ceres/ceres_backend.hpp"
#endif

namespace atnet::cli {

void say(const std::string& msg) { std::fprintf(stderr, "atnet: %s\n", msg.c_str()); }

void say_warnings(const std::vector<std::string>& warnings) {
  for (const auto& w : warnings) say("warning: " + w);
}

void json_warnings(Json& j, const std::vector<std::string>& warnings) {
  j.key("warnings").begin_array();
  for (const auto& w : warnings) j.value(w);
  j.end_array();
}

int usage_error(const std::string& msg, const char* help) {
  say(msg);
  std::fprintf(stderr, "\n%s", help);
  return 2;
}

void report_read(const atnet::io::ReadReport& rep) {
  for (const auto& w : rep.warnings) say("warning: " + w);
  for (std::size_t k = 0; k < rep.skipped_ats.size() && k < 10; ++k) {
    say("skipped: " + rep.skipped_ats[k]);
  }
  if (rep.skipped_ats.size() > 10) {
    say("skipped " + std::to_string(rep.skipped_ats.size()) + " bad ATs in all (" +
        std::to_string(rep.skipped_ats.size() - 10) + " more not listed)");
  }
  int unknown = 0;
  for (const auto& [tag, n] : rep.skipped_tags) unknown += n;
  if (unknown > 0) {
    say(rep.source + ": skipped " + std::to_string(unknown) + " records with unknown tags");
  }
}

std::optional<atnet::io::AnyNetwork> load(const std::string& path, bool skip_bad) {
  atnet::io::ReadOptions ro;
  ro.skip_bad_ats = skip_bad;
  auto r = atnet::io::read_network(path, ro);
  if (!r) {
    say(r.error().message);
    return std::nullopt;
  }
  report_read(
      std::visit([](const auto& l) -> const atnet::io::ReadReport& { return l.report; }, r.value()));
  return std::move(r).value();
}

bool read_common(Args& a, Common& c, std::string& error) {
  c.print.degrees = a.flag("degrees");
  c.json = a.flag("json");
  if (auto p = a.number("confidence")) c.print.confidence = *p;
  if (auto m = a.number("max-angle-sigma")) {
    if (!(*m > 0)) return error = "--max-angle-sigma must be a positive angle", false;
    c.trust.max_angle_sigma = c.print.degrees ? atnet::deg_to_rad(*m) : *m;
  }
  if (!a.ok()) {
    error = a.error();
    return false;
  }
  if (!(c.print.confidence > 0.0 && c.print.confidence < 1.0)) {
    error = "--confidence must be a probability in (0, 1)";
    return false;
  }
  return true;
}

std::set<std::string> with_solve_options(std::set<std::string> s) {
  for (const char* n : {"backend", "init", "algorithm", "robust", "robust-scale", "max-iterations",
                        "threads", "reference", "relinearise-threshold", "relinearise-interval",
                        "gate", "groups"}) {
    s.insert(n);
  }
  return s;
}

std::set<std::string> with_solve_flags(std::set<std::string> s) {
  s.insert("outliers");
  s.insert("suspect-odometry");
  return s;
}

std::set<std::string> with_outlier_options(std::set<std::string> s) {
  s.insert("outlier-quantile");
  s.insert("outlier-noise");
  return s;
}

namespace {

// The option --name, if given, into `out`: a whole number in [lo, hi], else false with the error
// "--name must be <what>".
bool read_whole(Args& a, const std::string& name, double lo, double hi, const char* what, int& out,
                std::string& error) {
  auto v = a.number(name);
  if (!v) return true;
  if (!(*v >= lo && *v <= hi) || *v != static_cast<int>(*v)) {
    error = "--" + name + " must be " + what;
    return false;
  }
  out = static_cast<int>(*v);
  return true;
}

}  // namespace

bool read_solve_options(Args& a, SolveOptions& s, std::string& error) {
  using namespace atnet::graph;
  auto& e = s.estimate;
  if (auto b = a.option("backend")) {
    auto v = parse_option<Backend>("--backend", *b);
    if (!v) return error = v.error().message, false;
    s.ceres = *v == Backend::kCeres;
#if !ATNET_HAVE_CERES
    if (s.ceres) {
      return error = "--backend ceres: this atnet was built without Ceres (install libceres-dev "
                     "and rebuild)",
             false;
    }
#endif
  }
  s.calibrate = a.flag("calibrate");
  if (auto g = a.option("groups")) {
    if (!s.calibrate) return error = "--groups goes with --calibrate", false;
    s.groups = *g;
  }
  if (auto i = a.option("init")) {
    auto v = parse_option<Initialisation>("--init", *i);
    if (!v) return error = v.error().message, false;
    e.initialisation = *v;
  }
  if (auto g = a.option("algorithm")) {
    auto v = parse_option<Algorithm>("--algorithm", *g);
    if (!v) return error = v.error().message, false;
    e.algorithm = *v;
  }
  if (auto r = a.option("robust")) {
    auto v = parse_option<RobustLoss>("--robust", *r);
    if (!v) return error = v.error().message, false;
    e.loss = *v;
  }
  if (auto v = a.number("robust-scale")) {
    if (!(*v > 0)) return error = "--robust-scale must be positive", false;
    e.loss_scale = *v;
  }
  if (!read_whole(a, "max-iterations", 1, 1e6, "a whole number from 1 to 1000000", e.max_iterations,
                  error) ||
      !read_whole(a, "threads", 1, 256, "a whole number from 1 to 256", e.threads, error)) {
    return false;
  }
  if (auto r = a.option("reference")) s.reference_name = *r;
  if (auto v = a.number("relinearise-threshold")) {
    if (!(*v >= 0)) return error = "--relinearise-threshold must be >= 0", false;
    s.recursive.relinearise_threshold = *v;
  }
  if (!read_whole(a, "relinearise-interval", 1, 1e9, "a whole number >= 1",
                  s.recursive.relinearise_interval, error)) {
    return false;
  }
  if (auto g = a.number("gate")) {
    if (!(*g > 0 && *g < 1)) return error = "--gate must be a probability in (0, 1)", false;
    s.recursive.gate_probability = *g;
  }
  s.outliers = a.flag("outliers");
  if (a.flag("suspect-odometry")) {
    if (!s.outliers) return error = "--suspect-odometry goes with --outliers", false;
    s.outlier.trust_odometry = false;
  }
  if (auto q = a.number("outlier-quantile")) {
    if (!s.outliers) return error = "--outlier-quantile goes with --outliers", false;
    if (!(*q > 0 && *q < 1)) return error = "--outlier-quantile must be a probability in (0, 1)", false;
    s.outlier.probability = *q;
  }
  if (auto v = a.option("outlier-noise")) {
    if (!s.outliers) return error = "--outlier-noise goes with --outliers", false;
    auto n = parse_option<OutlierNoise>("--outlier-noise", *v);
    if (!n) return error = n.error().message, false;
    s.outlier.scale_from_data = *n == OutlierNoise::kData;
  }
  if (s.outliers && s.ceres)
    return error = "--outliers solves with the native estimator (not --backend ceres)", false;
  if (s.outliers && s.estimate.loss != RobustLoss::kNone)
    return error = "--outliers replaces a robust loss (the truncation is its loss): drop --robust",
           false;
  s.recursive.gate_loop_closures = s.outliers;
  s.recursive.trust_odometry = s.outlier.trust_odometry;
  if (!a.ok()) return error = a.error(), false;
  return true;
}

template <class Pose>
OutlierReport outlier_report(const atnet::graph::Network<Pose>& net,
                             const atnet::graph::RobustEstimate<Pose>& r) {
  OutlierReport rep;
  rep.trusted = r.trusted;
  rep.judged = net.at_count() - r.trusted;
  rep.settled = r.settled;
  rep.noise_scale = r.noise_scale;
  rep.note = r.note;
  for (const auto& o : r.outliers) {
    const auto& e = net.at(o.at);
    rep.rejected.push_back(
        {e.name, net.frame(e.from).name, net.frame(e.to).name, e.line, o.chi2, o.threshold});
  }
  return rep;
}

void json_outliers(Json& j, const OutlierReport& report) {
  j.key("outliers").begin_array();
  for (const auto& o : report.rejected) {
    j.begin_object().key("name").value(o.name).key("line").value(o.line);
    j.key("from").value(o.from).key("to").value(o.to);
    j.key("chi2").value(o.chi2).key("threshold").value(o.threshold).end_object();
  }
  j.end_array();
}

std::vector<std::string> outlier_lines(const std::string& file, const OutlierReport& r) {
  std::vector<std::string> out;
  std::string s = file + ": " + std::to_string(r.rejected.size()) + " false AT" +
                  (r.rejected.size() == 1 ? "" : "s") + " rejected of " + std::to_string(r.judged) +
                  " judged" + (r.trusted > 0 ? " (" + std::to_string(r.trusted) + " odometry ATs trusted)" : "");
  if (r.noise_scale != 1.0)
    s += ", thresholds at the loop closures' noise (x" + fmt(r.noise_scale, 4) + " the file's)";
  for (std::size_t k = 0; k < r.rejected.size() && k < 10; ++k) {
    const auto& o = r.rejected[k];
    s += std::string(k ? ", " : ": ") + "'" + o.name + "' (" +
         (o.line > 0 ? "line " + std::to_string(o.line) + ", " : "") + o.from + " -> " + o.to +
         ", χ² " + fmt(o.chi2, 4) + (o.chi2 > o.threshold ? " > " : " <= ") +
         fmt(o.threshold, 4) + ")";
  }
  if (r.rejected.size() > 10) s += ", ... (" + std::to_string(r.rejected.size() - 10) + " more)";
  out.push_back(s);
  if (!r.settled) {
    out.push_back(file + ": the set of rejected ATs still changed at the last re-judgement; the "
                         "answer is the solve of the ATs kept then");
  }
  if (!r.note.empty()) out.push_back(file + ": " + r.note);
  return out;
}

template <class Pose>
atnet::Expected<atnet::graph::RobustEstimate<Pose>> solve_robust(
    const atnet::graph::Network<Pose>& net, const SolveOptions& s) {
  atnet::graph::EstimateOptions o = s.estimate;
  if (!s.reference_name.empty()) {
    auto f = net.frame_named(s.reference_name);
    if (!f) return atnet::Error{f.error().message + " (--reference)"};
    o.reference = {*f};
  }
  return atnet::graph::estimate_without_outliers(net, o, s.outlier);
}

template <class Pose>
atnet::Expected<OutlierReport> remove_outliers_in_place(atnet::graph::Network<Pose>& net,
                                                        const SolveOptions& s,
                                                        const std::string& file) {
  auto r = solve_robust(net, s);
  if (!r) return atnet::Error{file + ": --outliers: " + r.error().message};
  OutlierReport rep = outlier_report(net, r.value());
  for (const auto& line : outlier_lines(file, rep)) say(line);
  net = std::move(r->inliers);
  return rep;
}

template <class Pose>
atnet::Expected<atnet::graph::CalibrateOptions> calibrate_options(
    const atnet::graph::Network<Pose>& net, const SolveOptions& s, const std::string& file,
    CalibrateFailure* failure) {
  auto usage = [&](const std::string& m) {
    *failure = {m, true};
    return atnet::Error{m};
  };
  if (auto g = atnet::graph::at_groups(net, s.groups); !g) {
    return usage(file + ": --groups: " + g.error().message);
  }
  atnet::graph::CalibrateOptions co;
  co.groups = s.groups;
  co.estimate = s.estimate;  // calibrate() itself drops a robust loss
  if (!s.reference_name.empty()) {
    auto f = net.frame_named(s.reference_name);
    if (!f) return usage(file + ": " + f.error().message + " (--reference)");
    co.estimate.reference = {*f};
  }
  return co;
}

template <class Pose>
std::optional<CalibrateFailure> calibrate_in_place(atnet::graph::Network<Pose>& net,
                                                   const SolveOptions& s, const std::string& file) {
  if (!s.calibrate) return std::nullopt;
  CalibrateFailure failure;
  auto co = calibrate_options(net, s, file, &failure);
  if (!co) return failure;
  auto c = atnet::graph::calibrate(net, co.value());
  if (!c) return CalibrateFailure{file + ": " + c.error().message, false};
  std::string note = file + ": calibrated:";
  for (const auto& g : c->groups) {
    note += " " + g.name + (g.estimable ? " x" + fmt(g.scale, 4) : " not estimable (" + g.note + ")");
  }
  if (!c->excluded.empty()) {
    note += "; " + std::to_string(c->excluded.size()) + " AT(s) left out as gross errors";
  }
  say(note);
  net = std::move(c->network);
  return std::nullopt;
}

template <class Pose>
atnet::Expected<atnet::graph::Estimate<Pose>> solve(const atnet::graph::Network<Pose>& net,
                                              const SolveOptions& s) {
  atnet::graph::EstimateOptions o = s.estimate;
  if (!s.reference_name.empty()) {
    auto f = net.frame_named(s.reference_name);
    if (!f) return atnet::Error{f.error().message + " (--reference)"};
    o.reference = {*f};
  }
#if ATNET_HAVE_CERES
  if (s.ceres) return atnet::ceres_backend::estimate(net, o);
#endif
  return atnet::graph::estimate(net, o);
}

template <class Pose>
RecursiveProgress<Pose> recursive_progress(
    const atnet::graph::Network<Pose>& net,
    const std::function<void(atnet::graph::AtId, const atnet::graph::StepReport&)>& each) {
  const bool bar = stderr_is_terminal() && net.at_count() >= 2000;
  auto shown = std::make_shared<int>(-1);
  const int total = net.at_count();
  RecursiveProgress<Pose> p;
  p.step = [bar, shown, total, each](atnet::graph::AtId k, const atnet::graph::StepReport& step,
                                     const atnet::graph::RecursiveEstimator<Pose>& r) {
    if (each) each(k, step);
    if (!bar) return;
    const int done = r.network().at_count();
    const int pct = static_cast<int>(100.0 * done / total);
    if (pct != *shown) {
      *shown = pct;
      std::fprintf(stderr, "\rrecursive: %d%% (%d of %d ATs)\033[K", pct, done, total);
    }
  };
  p.done = [shown] {
    if (*shown >= 0) std::fprintf(stderr, "\r\033[K");  // (cleared, as the other progress lines are)
  };
  return p;
}

template <class Pose>
atnet::Expected<atnet::graph::RecursiveEstimator<Pose>> recursive_map(
    const atnet::graph::Network<Pose>& net, const SolveOptions& s, bool finish,
    atnet::graph::ReplayReport* report,
    const std::function<void(atnet::graph::AtId, const atnet::graph::StepReport&)>& each) {
  auto progress = recursive_progress(net, each);
  auto rec = atnet::graph::replay<Pose>(net, s.recursive, progress.step, report);
  progress.done();
  if (!rec) return rec.error();
  if (!finish) return rec;
  if (auto r = rec->relinearise(s.estimate.max_iterations); !r) return r.error();
  return rec;
}

std::vector<std::string> rejected_sensings(const atnet::graph::ReplayReport& report, double gate) {
  std::vector<std::string> out;
  for (const auto& o : report.sensings) {
    if (o.applied) continue;
    std::string s = std::string(o.loop_closure ? "loop closure '" : "sensing '") + o.name + "'" +
                    (o.line ? " (line " + std::to_string(o.line) + ")" : "");
    if (!o.note.empty()) {
      s += ": " + o.note;
    } else {
      s += " rejected: d² " + fmt(o.distance_squared, 4) + " above " + fmt(o.threshold, 4) +
           " (χ² gate at " + fmt(gate, 4) + "); the map is unchanged";
    }
    out.push_back(s);
  }
  return out;
}

void json_rejected(Json& j, const atnet::graph::ReplayReport& report) {
  j.key("rejected").begin_array();
  for (const auto& o : report.sensings) {
    if (o.applied) continue;
    j.begin_object().key("name").value(o.name).key("line").value(o.line);
    j.key("merged").value(o.merged).key("polar").value(o.polar);
    j.key("loop_closure").value(o.loop_closure);
    if (o.note.empty()) {
      j.key("d2").value(o.distance_squared).key("threshold").value(o.threshold);
    } else {
      j.key("note").value(o.note);
    }
    j.end_object();
  }
  j.end_array();
}

template <class Pose>
atnet::Expected<atnet::graph::FrameId> map_frame(const atnet::graph::RecursiveEstimator<Pose>& map,
                                           const std::string& name) {
  auto f = map.network().find_frame(name);
  if (!f) return atnet::Error{"frame '" + name + "' is not reached by any AT in log order"};
  return *f;
}

#define ATNET_INSTANTIATE(Pose)                                                                   \
  template std::optional<CalibrateFailure> calibrate_in_place(                                  \
      atnet::graph::Network<Pose>&, const SolveOptions&, const std::string&);                   \
  template atnet::Expected<atnet::graph::CalibrateOptions> calibrate_options(                   \
      const atnet::graph::Network<Pose>&, const SolveOptions&, const std::string&,             \
      CalibrateFailure*);                                                                       \
  template atnet::Expected<atnet::graph::RecursiveEstimator<Pose>> recursive_map(                       \
      const atnet::graph::Network<Pose>&, const SolveOptions&, bool, atnet::graph::ReplayReport*,   \
      const std::function<void(atnet::graph::AtId, const atnet::graph::StepReport&)>&);           \
  template RecursiveProgress<Pose> recursive_progress(                                          \
      const atnet::graph::Network<Pose>&,                                                     \
      const std::function<void(atnet::graph::AtId, const atnet::graph::StepReport&)>&);       \
  template atnet::Expected<atnet::graph::FrameId> map_frame(const atnet::graph::RecursiveEstimator<Pose>&, \
                                                      const std::string&);                     \
  template OutlierReport outlier_report(const atnet::graph::Network<Pose>&,                       \
                                        const atnet::graph::RobustEstimate<Pose>&);              \
  template atnet::Expected<atnet::graph::RobustEstimate<Pose>> solve_robust(                      \
      const atnet::graph::Network<Pose>&, const SolveOptions&);                                   \
  template atnet::Expected<OutlierReport> remove_outliers_in_place(                              \
      atnet::graph::Network<Pose>&, const SolveOptions&, const std::string&);

ATNET_INSTANTIATE(atnet::Pose2)
ATNET_INSTANTIATE(atnet::Pose3)
#undef ATNET_INSTANTIATE

template atnet::Expected<atnet::graph::Estimate<atnet::Pose2>> solve(const atnet::graph::Network<atnet::Pose2>&,
                                                            const SolveOptions&);
template atnet::Expected<atnet::graph::Estimate<atnet::Pose3>> solve(const atnet::graph::Network<atnet::Pose3>&,
                                                            const SolveOptions&);

bool stderr_is_terminal() { return isatty(2) == 1; }

void return_freed_memory() {
#if defined(__GLIBC__)
  malloc_trim(0);
#endif
}

}  // namespace atnet::cli
