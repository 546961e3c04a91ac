#include "atnet/tasks/solve_request.hpp"

#include <cmath>
#include <cstdlib>

#include "atnet/io/json.hpp"

#if ATNET_HAVE_CERES
#include "atnet/ceres/ceres_backend.hpp"
#endif

namespace atnet::tasks {

using graph::Backend;

const std::vector<std::string>& request_options() {
  static const std::vector<std::string> names = {
      "backend", "init", "algorithm", "robust", "robust-scale", "max-iterations", "threads",
      "reference", "relinearise-threshold", "relinearise-interval", "gate", "groups"};
  return names;
}

const std::vector<std::string>& request_flags() {
  static const std::vector<std::string> names = {"outliers", "suspect-odometry", "calibrate"};
  return names;
}

const std::vector<std::string>& outlier_search_options() {
  static const std::vector<std::string> names = {"outlier-quantile", "outlier-noise"};
  return names;
}

namespace {

// The options' reader: each value parsed once, the first problem kept.
struct Reader {
  const GivenOptions& given;
  std::string error;

  std::optional<std::string> text(const std::string& name) const { return given.text(name); }
  std::string spelled(const std::string& name) const { return given.spelled(name); }

  std::optional<double> number(const std::string& name) {
    auto t = text(name);
    if (!t || !error.empty()) return std::nullopt;
    auto v = graph::parse_number_option(spelled(name), *t);
    if (!v) return error = v.error().message, std::nullopt;
    return *v;
  }
  // A whole number in [lo, hi] into `out`, else "NAME must be <what>".
  void whole(const std::string& name, double lo, double hi, const char* what, int& out) {
    auto v = number(name);
    if (!v) return;
    if (!(*v >= lo && *v <= hi) || *v != static_cast<int>(*v)) {
      fail(spelled(name) + " must be " + what);
      return;
    }
    out = static_cast<int>(*v);
  }
  template <class E>
  void word(const std::string& name, E& out) {
    auto t = text(name);
    if (!t || !error.empty()) return;
    auto v = graph::parse_option<E>(spelled(name), *t);
    if (!v) return fail(v.error().message);
    out = *v;
  }
  void fail(const std::string& message) {
    if (error.empty()) error = message;
  }
  // "NAME goes with OTHER" when NAME was given without the flag OTHER.
  bool needs(bool given_name, const std::string& name, bool other_set, const std::string& other) {
    if (given_name && !other_set) fail(spelled(name) + " goes with " + spelled(other));
    return given_name && other_set;
  }
};

}  // namespace

Expected<SolveRequest> read_solve_request(const GivenOptions& given) {
  Reader r{given, {}};
  SolveRequest s;
  s.spelled = given.spelled;
  auto& e = s.estimate;
  r.word("backend", s.backend);
#if !ATNET_HAVE_CERES
  if (r.error.empty() && s.backend == Backend::kCeres) {
    r.fail(r.spelled("backend") +
           " ceres: this atnet was built without Ceres (install libceres-dev and rebuild)");
  }
#endif
  s.calibrate = given.flag("calibrate");
  if (auto g = r.text("groups"); r.needs(g.has_value(), "groups", s.calibrate, "calibrate")) {
    s.groups = *g;
  }
  r.word("init", e.initialisation);
  r.word("algorithm", e.algorithm);
  r.word("robust", e.loss);
  if (auto v = r.number("robust-scale")) {
    if (!(*v > 0)) r.fail(r.spelled("robust-scale") + " must be positive");
    e.loss_scale = *v;
  }
  r.whole("max-iterations", 1, 1e6, "a whole number from 1 to 1000000", e.max_iterations);
  r.whole("threads", 1, 256, "a whole number from 1 to 256", e.threads);
  if (auto t = r.text("reference")) s.reference = *t;
  if (auto v = r.number("relinearise-threshold")) {
    if (!(*v >= 0)) r.fail(r.spelled("relinearise-threshold") + " must be >= 0");
    s.recursive.relinearise_threshold = *v;
  }
  r.whole("relinearise-interval", 1, 1e9, "a whole number >= 1", s.recursive.relinearise_interval);
  if (auto g = r.number("gate")) {
    if (!(*g > 0 && *g < 1)) r.fail(r.spelled("gate") + " must be a probability in (0, 1)");
    s.recursive.gate_probability = *g;
  }
  s.outliers = given.flag("outliers");
  if (r.needs(given.flag("suspect-odometry"), "suspect-odometry", s.outliers, "outliers")) {
    s.outlier.trust_odometry = false;
  }
  if (auto q = r.text("outlier-quantile");
      r.needs(q.has_value(), "outlier-quantile", s.outliers, "outliers")) {
    if (auto p = r.number("outlier-quantile")) {
      if (!(*p > 0 && *p < 1))
        r.fail(r.spelled("outlier-quantile") + " must be a probability in (0, 1)");
      s.outlier.probability = *p;
    }
  }
  if (auto v = r.text("outlier-noise");
      r.needs(v.has_value(), "outlier-noise", s.outliers, "outliers")) {
    graph::OutlierNoise n = graph::OutlierNoise::kFile;
    r.word("outlier-noise", n);
    s.outlier.scale_from_data = n == graph::OutlierNoise::kData;
  }
  if (s.outliers && s.backend == Backend::kCeres) {
    r.fail(r.spelled("outliers") + " solves with the native estimator (not " +
           r.spelled("backend") + " ceres)");
  }
  if (s.outliers && e.loss != graph::RobustLoss::kNone) {
    r.fail(r.spelled("outliers") + " replaces a robust loss (the truncation is its loss): drop " +
           r.spelled("robust"));
  }
  s.recursive.gate_loop_closures = s.outliers;
  s.recursive.trust_odometry = s.outlier.trust_odometry;
  if (!r.error.empty()) return Error{r.error};
  return s;
}

template <class Pose>
Expected<graph::EstimateOptions> estimate_options(const graph::Network<Pose>& net,
                                                  const SolveRequest& request) {
  graph::EstimateOptions o = request.estimate;
  if (!request.reference.empty()) {
    auto f = net.frame_named(request.reference);
    if (!f) return Error{f.error().message + " (" + request.spelled("reference") + ")"};
    o.reference = {*f};
  }
  return o;
}

template <class Pose>
Expected<graph::Estimate<Pose>> solve(const graph::Network<Pose>& net, const SolveRequest& request) {
  auto o = estimate_options(net, request);
  if (!o) return o.error();
#if ATNET_HAVE_CERES
  if (request.backend == Backend::kCeres) return ceres_backend::estimate(net, o.value());
#else
  if (request.backend == Backend::kCeres) {
    return Error{"the Ceres backend: this atnet was built without Ceres"};
  }
#endif
  return graph::estimate(net, o.value());
}

template <class Pose>
Expected<graph::RobustEstimate<Pose>> solve_robust(const graph::Network<Pose>& net,
                                                   const SolveRequest& request) {
  auto o = estimate_options(net, request);
  if (!o) return o.error();
  return graph::estimate_without_outliers(net, o.value(), request.outlier);
}

template <class Pose>
OutlierReport outlier_report(const graph::Network<Pose>& net, const graph::RobustEstimate<Pose>& r) {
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

std::vector<std::string> outlier_lines(const std::string& file, const OutlierReport& r) {
  using io::fmt;
  std::vector<std::string> out;
  std::string s = file + ": " + std::to_string(r.rejected.size()) + " false AT" +
                  (r.rejected.size() == 1 ? "" : "s") + " rejected of " + std::to_string(r.judged) +
                  " judged" +
                  (r.trusted > 0 ? " (" + std::to_string(r.trusted) + " odometry ATs trusted)" : "");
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
Expected<OutlierReport> remove_outliers(graph::Network<Pose>& net, const SolveRequest& request) {
  auto r = solve_robust(net, request);
  if (!r) return r.error();
  OutlierReport rep = outlier_report(net, r.value());
  net = std::move(r->inliers);
  return rep;
}

template <class Pose>
Expected<graph::CalibrateOptions> calibrate_options(const graph::Network<Pose>& net,
                                                    const SolveRequest& request) {
  if (auto g = graph::at_groups(net, request.groups); !g) {
    return Error{request.spelled("groups") + ": " + g.error().message};
  }
  graph::CalibrateOptions co;
  co.groups = request.groups;
  co.estimate = request.estimate;  // calibrate() itself drops a robust loss
  if (!request.reference.empty()) {
    auto f = net.frame_named(request.reference);
    if (!f) return Error{f.error().message + " (" + request.spelled("reference") + ")"};
    co.estimate.reference = {*f};
  }
  return co;
}

template <class Pose>
std::string calibration_summary(const graph::Calibration<Pose>& c) {
  std::string note = "calibrated:";
  for (const auto& g : c.groups) {
    note += " " + g.name +
            (g.estimable ? " x" + io::fmt(g.scale, 4) : " not estimable (" + g.note + ")");
  }
  if (!c.excluded.empty()) {
    note += "; " + std::to_string(c.excluded.size()) + " AT(s) left out as gross errors";
  }
  return note;
}

template <class Pose>
Expected<CalibrationDone> calibrate_in_place(graph::Network<Pose>& net, const SolveRequest& request,
                                             bool* usage) {
  if (usage) *usage = false;
  if (!request.calibrate) return CalibrationDone{};
  auto co = calibrate_options(net, request);
  if (!co) {
    if (usage) *usage = true;
    return co.error();
  }
  auto c = graph::calibrate(net, co.value());
  if (!c) return c.error();
  CalibrationDone done{calibration_summary(c.value())};
  net = std::move(c->network);
  return done;
}

template <class Pose>
Expected<Prepared> prepare_in_place(graph::Network<Pose>& net, const SolveRequest& request,
                                    bool remove_outliers, bool* usage) {
  Prepared out;
  auto c = calibrate_in_place(net, request, usage);
  if (!c) return c.error();
  out.calibration = std::move(c->summary);
  if (request.outliers && remove_outliers) {
    auto r = tasks::remove_outliers(net, request);
    if (!r) return Error{request.spelled("outliers") + ": " + r.error().message};
    out.outliers = std::move(r).value();
  }
  return out;
}

#define ATNET_INSTANTIATE(Pose)                                                                   \
  template Expected<graph::EstimateOptions> estimate_options(const graph::Network<Pose>&,         \
                                                             const SolveRequest&);                \
  template Expected<graph::Estimate<Pose>> solve(const graph::Network<Pose>&, const SolveRequest&); \
  template Expected<graph::RobustEstimate<Pose>> solve_robust(const graph::Network<Pose>&,         \
                                                              const SolveRequest&);               \
  template OutlierReport outlier_report(const graph::Network<Pose>&,                              \
                                        const graph::RobustEstimate<Pose>&);                      \
  template Expected<OutlierReport> remove_outliers(graph::Network<Pose>&, const SolveRequest&);   \
  template Expected<graph::CalibrateOptions> calibrate_options(const graph::Network<Pose>&,       \
                                                               const SolveRequest&);              \
  template std::string calibration_summary(const graph::Calibration<Pose>&);                      \
  template Expected<CalibrationDone> calibrate_in_place(graph::Network<Pose>&, const SolveRequest&, \
                                                        bool*);          \
  template Expected<Prepared> prepare_in_place(graph::Network<Pose>&, const SolveRequest&, bool,  \
                                               bool*);

ATNET_INSTANTIATE(Pose2)
ATNET_INSTANTIATE(Pose3)
#undef ATNET_INSTANTIATE

}  // namespace atnet::tasks
