#include "atnet/tasks/study_json.hpp"

#include <algorithm>

#include "atnet/graph/options.hpp"
#include "atnet/tasks/solve_file.hpp"

namespace atnet::tasks {

namespace {

// The first `n` bytes of `s`, or fewer so that no UTF-8 character (⊕, ⊗) is cut.
std::string utf8_prefix(const std::string& s, std::size_t n) {
  if (s.size() <= n) return s;
  while (n > 0 && (static_cast<unsigned char>(s[n]) & 0xC0) == 0x80) --n;
  return s.substr(0, n);
}

}  // namespace

std::string shown_expression(const std::string& e, bool verbose) {
  constexpr std::size_t kShown = 300;
  if (verbose || e.size() <= kShown) return e;
  return utf8_prefix(e, kShown) + "\u2026 (" + std::to_string(e.size()) +
         " characters; --verbose prints all)";
}

template <class Pose>
std::string reduction_summary(const graph::Reduction<Pose>& red, bool all) {
  std::string s = std::to_string(red.series_steps) + " series, " +
                  std::to_string(red.parallel_steps) + " parallel, " +
                  std::to_string(red.delta_y_steps) + " Delta-Y and " +
                  std::to_string(red.deleted.size()) + " deletion steps";
  if (red.clipped) s += " (" + std::to_string(red.clipped) + " Delta-Y half-sums clipped to PSD)";
  if (red.delta_y_one_pass) {
    s += " (" + std::to_string(red.delta_y_one_pass) +
         " Delta-Y triangles kept their one-pass sides: a singular covariance or no convergence)";
  }
  if (!red.deleted.empty()) {
    s += "; deleted:";
    const std::size_t n = all ? red.deleted.size() : std::min<std::size_t>(10, red.deleted.size());
    for (std::size_t k = 0; k < n; ++k) {
      const std::string& d = red.deleted[k];
      s += (k ? "; " : " ") + (!all && d.size() > 80 ? utf8_prefix(d, 80) + "\u2026" : d);
    }
    if (n < red.deleted.size())
      s += "; ... (" + std::to_string(red.deleted.size() - n) + " more; --verbose lists all)";
  }
  return s;
}

template <class Pose>
void json_reduction(io::Json& j, const graph::Reduction<Pose>& red,
                    graph::ReduceStrategy strategy, bool consistent_delta_y) {
  j.key("kind").value(graph::word(red.kind));
  j.key("strategy").value(graph::word(strategy));
  j.key("delta_y_means").value(graph::word(consistent_delta_y ? graph::DeltaYMeans::kConsistent
                                                                   : graph::DeltaYMeans::kMerged));
  j.key("steps").begin_object();
  j.key("series").value(red.series_steps).key("parallel").value(red.parallel_steps);
  j.key("delta_y").value(red.delta_y_steps);
  j.key("deletions").value(static_cast<int>(red.deleted.size()));
  j.key("deletion_rounds").value(red.deletion_rounds).key("clipped").value(red.clipped);
  j.key("delta_y_one_pass").value(red.delta_y_one_pass);
  j.end_object();
  j.key("deleted").begin_array();
  for (const auto& d : red.deleted) j.value(d);
  j.end_array();
  j.key("used").begin_array();
  for (const auto& u : red.used) j.value(u);
  j.end_array().key("pruned").begin_array();
  for (const auto& u : red.pruned) j.value(u);
  j.end_array();
}

template <class Pose>
void json_reduce_answer(io::Json& j, const std::string& file, const std::string& from,
                        const std::string& to, const graph::Reduction<Pose>& red,
                        const std::vector<std::string>& warnings, const PrintOptions& print,
                        graph::ReduceStrategy strategy, bool consistent_delta_y, bool steps) {
  j.begin_object().key("file").value(file).key("from").value(from).key("to").value(to);
  j.key("method").value("reduce");
  json_warnings(j, warnings);
  json_at(j, red.at, print);
  j.key("expression").value(red.expression);
  j.key("expression_ascii").value(red.expression_ascii);
  json_reduction(j, red, strategy, consistent_delta_y);
  if (steps) {
    j.key("step_log").begin_array();
    for (const auto& st : red.steps) j.value(st);
    j.end_array();
  }
  j.end_object();
}

template <class Pose>
void json_first_order_test(io::Json& j, const FirstOrderTest<Pose>& t) {
  j.key("first_order_test").begin_object().key("passed").value(t.passed());
  j.key("failures").begin_array();
  for (const auto& f : t.failures) j.value(f);
  j.end_array();
  j.key("coverage").begin_object();
  for (size_t k = 0; k < t.coverage.size(); ++k) {
    j.key(io::fmt(100 * t.probabilities[k], 3)).value(t.coverage[k]);
  }
  j.end_object();
  j.key("mean_nees").value(t.mean_nees).key("ks_distance").value(t.ks_distance);
  std::vector<double> ratio(t.variance_ratio.data(), t.variance_ratio.data() + Pose::kDof);
  j.key("variance_ratio").numbers(ratio);
  j.key("sampled_covariance").rows(t.sampled_covariance);
  j.end_object();
}

template <class Pose>
std::string compare_note(const graph::CompareRow<Pose>& row) {
  if (!row.reduction) return row.note;
  const auto& r = *row.reduction;
  return shown_expression(r.expression, false) + " [" + graph::word(r.kind) + "; " +
         reduction_summary(r, false) + "]";
}

template <class Pose>
void json_comparison(io::Json& j, const std::string& file, const std::string& from,
                     const std::string& to, const graph::Comparison<Pose>& study,
                     const PrintOptions& print, const OutlierReport* rejected) {
  const auto& mc_run = study.monte_carlo;
  const auto& full = study.first_order_test;
  j.begin_object().key("file").value(file).key("from").value(from).key("to").value(to);
  json_warnings(j, study.warnings);
  if (rejected) json_outliers(j, *rejected);
  j.key("methods").begin_array();
  for (const auto& e : study.rows) {
    const std::string note = compare_note(e);
    j.begin_object().key("method").value(e.method);
    if (e.at) {
      json_at(j, *e.at, print);
      j.key("mahalanobis_to_global").value(e.mahalanobis_to_global);
      j.key("covariance_relative_difference").value(e.covariance_relative_difference);
    } else {
      j.key("error").value(note);
    }
    if (e.at && !note.empty()) j.key("note").value(note);
    if (e.method == "monte carlo" && mc_run) {
      j.key("draws").value(mc_run->draws);
      j.key("failed_draws").value(mc_run->failed);
      j.key("seconds").value(mc_run->seconds);
      if (full) json_first_order_test(j, *full);
    }
    j.end_object();
  }
  j.end_array().end_object();
}

#define ATNET_INSTANTIATE(Pose)                                                                   \
  template std::string reduction_summary(const graph::Reduction<Pose>&, bool);                   \
  template void json_reduction(io::Json&, const graph::Reduction<Pose>&, graph::ReduceStrategy,  \
                               bool);                                                            \
  template void json_reduce_answer(io::Json&, const std::string&, const std::string&,            \
                                   const std::string&, const graph::Reduction<Pose>&,            \
                                   const std::vector<std::string>&, const PrintOptions&,         \
                                   graph::ReduceStrategy, bool, bool);                           \
  template void json_first_order_test(io::Json&, const FirstOrderTest<Pose>&);                   \
  template std::string compare_note(const graph::CompareRow<Pose>&);                             \
  template void json_comparison(io::Json&, const std::string&, const std::string&,               \
                                const std::string&, const graph::Comparison<Pose>&,              \
                                const PrintOptions&, const OutlierReport*);
ATNET_INSTANTIATE(Pose2)
ATNET_INSTANTIATE(Pose3)
#undef ATNET_INSTANTIATE

}  // namespace atnet::tasks
