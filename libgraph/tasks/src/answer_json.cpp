#include "atnet/tasks/answer_json.hpp"

#include <algorithm>
#include <cmath>

#include "atnet/angle.hpp"
#include "atnet/gaussian.hpp"
#include "atnet/tasks/solve_file.hpp"
#include "atnet/top_view.hpp"

namespace atnet::tasks {

template <class Pose>
void json_at(io::Json& j, const ApproxTransform<Pose>& a, const PrintOptions& o) {
  j.key("mean").numbers(io::mean_list(a.mean, o.degrees));
  j.key("covariance").rows(a.cov);
  std::vector<double> sd;
  for (int i = 0; i < Pose::kDof; ++i) sd.push_back(std::sqrt(std::max(a.cov(i, i), 0.0)));
  j.key("sigma").numbers(sd);
  const Ellipse e = position_ellipse(a, o.confidence);
  j.key("ellipse").begin_object();
  j.key("half_major").value(e.half_major);
  j.key("half_minor").value(e.half_minor);
  j.key("angle").value(o.degrees ? rad_to_deg(e.angle) : e.angle);
  j.key("confidence").value(o.confidence);
  j.end_object();
}

void json_warnings(io::Json& j, const std::vector<std::string>& warnings) {
  j.key("warnings").begin_array();
  for (const auto& w : warnings) j.value(w);
  j.end_array();
}

void json_rejected(io::Json& j, const graph::ReplayReport& report) {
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
void json_query_answer(io::Json& j, const std::string& file, const std::string& from,
                       const std::string& to, const std::string& method,
                       const ApproxTransform<Pose>& result, const std::string& expression,
                       const std::vector<std::string>& warnings, const PrintOptions& print,
                       const graph::ReplayReport* replayed, const OutlierReport* rejected) {
  j.begin_object().key("file").value(file).key("from").value(from).key("to").value(to);
  j.key("method").value(method);
  json_at(j, result, print);
  if constexpr (Pose::kDof == 6) {
    const auto el = error_ellipsoid(result.mean.t, result.cov.template topLeftCorner<3, 3>(),
                                    print.confidence);
    j.key("ellipsoid")
        .begin_object()
        .key("half_axes")
        .numbers({el.half_axes(0), el.half_axes(1), el.half_axes(2)});
    j.key("axes").begin_array();
    for (int k = 0; k < 3; ++k) j.numbers({el.axes(0, k), el.axes(1, k), el.axes(2, k)});
    j.end_array().key("confidence").value(print.confidence).end_object();
  }
  if (!expression.empty()) j.key("expression").value(expression);
  json_warnings(j, warnings);
  if (replayed) json_rejected(j, *replayed);
  if (rejected) json_outliers(j, *rejected);
  j.end_object();
}

template <class Pose>
void json_frame_marginals(io::Json& j, const std::vector<graph::FrameMarginal<Pose>>& frames) {
  j.begin_array();
  for (const auto& f : frames) {
    j.begin_object().key("frame").value(f.frame);
    j.key("pose").numbers(io::mean_list(f.pose, false));
    j.key("covariance").rows(f.covariance);
    j.end_object();
  }
  j.end_array();
}

#define ATNET_INSTANTIATE(Pose)                                                                  \
  template void json_at(io::Json&, const ApproxTransform<Pose>&, const PrintOptions&);          \
  template void json_query_answer(io::Json&, const std::string&, const std::string&,            \
                                  const std::string&, const std::string&,                       \
                                  const ApproxTransform<Pose>&, const std::string&,             \
                                  const std::vector<std::string>&, const PrintOptions&,         \
                                  const graph::ReplayReport*, const OutlierReport*);        \
  template void json_frame_marginals(io::Json&, const std::vector<graph::FrameMarginal<Pose>>&);
ATNET_INSTANTIATE(Pose2)
ATNET_INSTANTIATE(Pose3)
#undef ATNET_INSTANTIATE

}  // namespace atnet::tasks
