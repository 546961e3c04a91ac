// The questions of `atnet query` and `atnet compare` for Python: atnet.query(network, pairs,
// method) by any method, atnet.compare(network, frm, to) every method side by side; both take
// atnet solve's options (calibrate=True and outliers=True make the network ready first, as the
// command line does).
#include <memory>

#include "atnet/graph/compare.hpp"
#include "atnet/graph/query.hpp"
#include "atnet/tasks/solve_request.hpp"
#include "convert.hpp"
#include "objects.hpp"

namespace atnet::python {

namespace {

using graph::FrameId;

py::dict prepared_dict(const tasks::Prepared& p) {
  py::dict d;
  d["calibration"] = p.calibration.empty() ? py::object(py::none()) : py::str(p.calibration);
  d["outliers"] = outliers_list(p.outliers);
  return d;
}

template <class Pose>
std::function<Expected<graph::Estimate<Pose>>(const graph::Network<Pose>&, const graph::EstimateOptions&)>
solver(const tasks::SolveRequest& so) {
  return [so](const graph::Network<Pose>& n, const graph::EstimateOptions&) { return tasks::solve(n, so); };
}

py::list query(const Network& net, const std::vector<std::pair<py::object, py::object>>& pairs,
               const std::string& method, const py::kwargs& kwargs) {
  const auto m = option_value<graph::QueryMethod>("method", method);
  const tasks::SolveRequest so = solve_options(kwargs);
  return std::visit(
      [&](const auto& n0) {
        using Pose = typename std::decay_t<decltype(*n0)>::PoseType;
        auto [n, prepared] = [&] {
          py::gil_scoped_release unlocked;
          return prepared_copy(n0, so, m != graph::QueryMethod::kRecursive);
        }();
        std::vector<std::pair<FrameId, FrameId>> ids;
        for (const auto& [a, b] : pairs) {
          ids.emplace_back(unwrap(n->frame_named(name_of(a))), unwrap(n->frame_named(name_of(b))));
        }
        graph::QueryOptions<Pose> qo;
        qo.method = m;
        qo.estimate = unwrap(tasks::estimate_options(*n, so));
        qo.recursive = so.recursive;
        qo.solve = solver<Pose>(so);
        graph::QueryResult<Pose> r;
        {
          py::gil_scoped_release unlocked;
          r = unwrap(graph::query(*n, ids, qo));
        }
        py::list out;
        for (const auto& a : r.answers) {
          py::dict d;
          d["from"] = n->frame(a.from).name;
          d["to"] = n->frame(a.to).name;
          d["at"] = AT{a.at};
          d["expression"] = a.expression;
          d["warnings"] = a.warnings;
          out.append(d);
        }
        return out;
      },
      net.net);
}

py::dict compare(const Network& net, const py::handle& from, const py::handle& to,
                 std::size_t samples, double seconds, std::uint64_t seed, const std::string& strategy,
                 const py::kwargs& kwargs) {
  const tasks::SolveRequest so = solve_options(kwargs);
  graph::ReduceOptions ro;
  ro.strategy = option_value<graph::ReduceStrategy>("strategy", strategy);
  if (!(seconds >= 0)) throw py::value_error("seconds must be >= 0");
  return std::visit(
      [&](const auto& n0) {
        using Pose = typename std::decay_t<decltype(*n0)>::PoseType;
        auto [n, prepared] = [&] {
          py::gil_scoped_release unlocked;
          return prepared_copy(n0, so, true);
        }();
        const FrameId a = unwrap(n->frame_named(name_of(from)));
        const FrameId b = unwrap(n->frame_named(name_of(to)));
        graph::CompareOptions<Pose> co;
        co.estimate = unwrap(tasks::estimate_options(*n, so));
        co.recursive = so.recursive;
        co.recursive.gate_loop_closures = false;  // (the false ATs are already left out)
        co.reduce = ro;
        co.solve = solver<Pose>(so);
        co.monte_carlo.max_draws = seconds > 0 ? 100000000 : samples;
        co.monte_carlo.seconds = seconds;
        co.monte_carlo.seed = seed;
        graph::Comparison<Pose> c;
        {
          py::gil_scoped_release unlocked;
          c = unwrap(graph::compare(*n, a, b, co));
        }
        py::list rows;
        for (const auto& row : c.rows) {
          py::dict d;
          d["method"] = row.method;
          d["at"] = row.at ? py::cast(AT{*row.at}) : py::object(py::none());
          d["note"] = row.note;
          d["expression"] = row.reduction ? py::str(row.reduction->expression) : py::object(py::none());
          d["mahalanobis_to_global"] = row.mahalanobis_to_global;
          d["covariance_relative_difference"] = row.covariance_relative_difference;
          rows.append(d);
        }
        py::dict out = prepared_dict(prepared);
        out["rows"] = rows;
        out["warnings"] = c.warnings;
        out["draws"] = c.monte_carlo ? py::cast(c.monte_carlo->draws) : py::object(py::none());
        out["first_order_passed"] =
            c.first_order_test ? py::cast(c.first_order_test->passed()) : py::object(py::none());
        return out;
      },
      net.net);
}

}  // namespace

void bind_study(py::module_& m) {
  m.def("query", &query, py::arg("network"), py::arg("pairs"), py::arg("method") = "global",
        "The AT of each (frm, to) pair's `to` relative to its `frm`, as atnet query answers it: "
        "method global, reduce, recursive or unscented; atnet solve's options as keywords. A "
        "list of dicts {from to at expression warnings}");
  m.def("compare", &compare, py::arg("network"), py::arg("frm"), py::arg("to"),
        py::arg("samples") = 0, py::arg("seconds") = 0.0, py::arg("seed") = 1,
        py::arg("strategy") = "auto",
        "The AT of `to` relative to `frm` by every method, as atnet compare gives it: a dict "
        "{rows: [{method at note expression mahalanobis_to_global "
        "covariance_relative_difference}], warnings, draws, first_order_passed, calibration, "
        "outliers}; samples Monte Carlo draws (or as many as fit in `seconds`), none by default");
}

}  // namespace atnet::python
