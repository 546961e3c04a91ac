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




#define ATNET_INSTANTIATE(Pose)                                                                  \
  template atnet::Expected<atnet::graph::ReduceOptions> reduce_options<Pose>(const ReduceArgs&); \
  /* (the reduction's summary and JSON: atnet/tasks/study_json.hpp) */
ATNET_INSTANTIATE(atnet::Pose2)
ATNET_INSTANTIATE(atnet::Pose3)
#undef ATNET_INSTANTIATE

}  // namespace atnet::cli
