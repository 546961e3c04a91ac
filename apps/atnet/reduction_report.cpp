#include "reduction_report.hpp"

#include "atnet/graph/options.hpp"

namespace atnet::cli {

std::set<std::string> with_reduce_options(std::set<std::string> s) {
  s.insert("strategy");
  s.insert("minimise");
  s.insert("delta-y-means");
  return s;
}

bool read_reduce_args(Args& a, ReduceArgs& r, std::string& error) {
  using atnet::graph::ReduceStrategy;
  r.verbose = a.flag("verbose");
  if (auto s = a.option("strategy")) {
    auto v = atnet::graph::parse_option<ReduceStrategy>("--strategy", *s);
    if (!v) return error = v.error().message, false;
    r.strategy = *v;
  }
  if (auto m = a.option("delta-y-means")) {
    auto v = atnet::graph::parse_option<atnet::graph::DeltaYMeans>("--delta-y-means", *m);
    if (!v) return error = v.error().message, false;
    r.consistent_delta_y = *v == atnet::graph::DeltaYMeans::kConsistent;
  }
  if (auto m = a.option("minimise")) {
    r.minimise.clear();
    std::size_t start = 0;
    while (true) {
      const std::size_t comma = m->find(',', start);
      r.minimise.push_back(m->substr(start, comma - start));
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
    for (const auto& c : r.minimise)
      if (c.empty()) return error = "--minimise takes component names separated by commas", false;
  }
  return true;
}

template <class Pose>
atnet::Expected<atnet::graph::ReduceOptions> reduce_options(const ReduceArgs& r) {
  atnet::graph::ReduceOptions o;
  o.strategy = r.strategy;
  o.record_steps = r.verbose;
  o.consistent_delta_y = r.consistent_delta_y;
  if (!r.minimise.empty()) {
    auto c = atnet::graph::components_named<Pose>(r.minimise);
    if (!c) return atnet::Error{"--minimise: " + c.error().message};
    o.minimise = c.value();
  }
  return o;
}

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
std::string reduction_summary(const atnet::graph::Reduction<Pose>& red, bool all) {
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
void json_reduction(Json& j, const atnet::graph::Reduction<Pose>& red,
                    atnet::graph::ReduceStrategy strategy, bool consistent_delta_y) {
  j.key("kind").value(atnet::graph::word(red.kind));
  j.key("strategy").value(atnet::graph::word(strategy));
  j.key("delta_y_means").value(atnet::graph::word(consistent_delta_y ? atnet::graph::DeltaYMeans::kConsistent
                                                                   : atnet::graph::DeltaYMeans::kMerged));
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

#define ATNET_INSTANTIATE(Pose)                                                                  \
  template atnet::Expected<atnet::graph::ReduceOptions> reduce_options<Pose>(const ReduceArgs&); \
  template std::string reduction_summary(const atnet::graph::Reduction<Pose>&, bool);          \
  template void json_reduction(Json&, const atnet::graph::Reduction<Pose>&,                    \
                               atnet::graph::ReduceStrategy, bool);
ATNET_INSTANTIATE(atnet::Pose2)
ATNET_INSTANTIATE(atnet::Pose3)
#undef ATNET_INSTANTIATE

}  // namespace atnet::cli
