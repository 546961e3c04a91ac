// The recursive (information-form Kalman) estimator for Python: atnet.Recursive(dimension), one
// AT at a time as a robot adds them, or Network.recursive(...) to replay a log in its order.
#include <memory>

#include "atnet/graph/options.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/sensing.hpp"
#include "convert.hpp"
#include "objects.hpp"

namespace atnet::python {

namespace {

using graph::FrameId;
graph::RecursiveOptions recursive_options(const py::kwargs& kwargs) {
  return solve_options(kwargs).recursive;
}

Recursive make(int dimension, const py::kwargs& kwargs) {
  const auto o = recursive_options(kwargs);
  if (dimension == 2) return Recursive{std::make_shared<graph::RecursiveEstimator<Pose2>>(o)};
  if (dimension == 3) return Recursive{std::make_shared<graph::RecursiveEstimator<Pose3>>(o)};
  throw py::value_error("dimension is 2 or 3");
}

template <class Pose>
FrameId frame_in(const graph::RecursiveEstimator<Pose>& r, const py::handle& name) {
  const std::string s = name_of(name);
  auto f = r.network().find_frame(s);
  if (!f) throw LibraryError("frame '" + s + "' is not in the map");
  return *f;
}

// The log replayed in its order (graph::replay), then re-linearised to the optimum unless
// finish is false.
Recursive replay(const Network& net, bool finish, const py::kwargs& kwargs) {
  const auto o = recursive_options(kwargs);
  return std::visit(
      [&](const auto& n) {
        using Pose = typename std::decay_t<decltype(*n)>::PoseType;
        py::gil_scoped_release unlocked;
        auto r = std::make_shared<graph::RecursiveEstimator<Pose>>(unwrap(graph::replay(*n, o)));
        if (finish) unwrap(r->relinearise());
        return Recursive{std::move(r)};
      },
      net.net);
}

}  // namespace

void bind_recursive(py::module_& m) {
  py::class_<Recursive>(m, "RecursiveEstimator",
                        "The recursive estimator: ATs added one at a time, any pair asked at any "
                        "time. Keywords: relinearise_threshold, relinearise_interval, gate")
      .def(py::init(&make), py::arg("dimension") = 2)
      .def_property_readonly("dimension", &Recursive::dimension)
      .def(
          "start",
          [](Recursive& self, const py::handle& reference, std::optional<py::array_t<double>> pose) {
            const std::string name = name_of(reference);
            std::visit(
                [&](auto& r) {
                  using Pose = std::decay_t<decltype(r->pose(0))>;
                  Pose p;
                  if (pose) {
                    if constexpr (Pose::kDof == 3) p = pose2_from(*pose); else p = pose3_from(*pose);
                  }
                  unwrap(r->start(name, p));
                },
                self.r);
          },
          py::arg("reference"), py::arg("pose") = py::none(),
          "Starts the map with its reference frame (the gauge) at a pose (default identity)")
      .def(
          "add",
          [](Recursive& self, const std::string& name, const py::handle& from,
             const py::handle& to, const AT& at) {
            const std::string a = name_of(from), b = name_of(to);
            return std::visit(
                [&](auto& r) {
                  using Pose = std::decay_t<decltype(r->pose(0))>;
                  const auto* x = std::get_if<ApproxTransform<Pose>>(&at.v);
                  if (!x) throw py::value_error("the AT's dimension is not the map's");
                  // The GIL stays held: the estimator is not safe for concurrent use.
                  const graph::StepReport s = unwrap(r->add(name, a, b, *x));
                  py::dict d;
                  d["kind"] = graph::word(s.kind);
                  d["relinearisations"] = s.relinearisations;
                  d["reordered"] = s.reordered;
                  d["adopted"] = s.adopted == graph::AdoptedFactor::kRelinearised ? "relinearised"
                                 : s.adopted == graph::AdoptedFactor::kReordered  ? "reordered"
                                                                                 : "";
                  return d;
                },
                self.r);
          },
          py::arg("name"), py::arg("frm"), py::arg("to"), py::arg("at"),
          "Adds the AT frm → to: a motion (one frame new) or a measurement (both known)")
      .def(
          "relative",
          [](const Recursive& self, const py::handle& from, const py::handle& to) {
            return std::visit(
                [&](const auto& r) {
                  const FrameId a = frame_in(*r, from), b = frame_in(*r, to);
                  return AT{unwrap(r->relative(a, b))};
                },
                self.r);
          },
          py::arg("frm"), py::arg("to"), "The AT of `to` relative to `frm`, now")
      .def(
          "pose",
          [](const Recursive& self, const py::handle& frame) {
            return std::visit(
                [&](const auto& r) { return mean_array(r->pose(frame_in(*r, frame))); }, self.r);
          },
          py::arg("frame"))
      .def_property_readonly("frames",
                             [](const Recursive& self) {
                               return std::visit(
                                   [](const auto& r) { return frame_names(r->network()); }, self.r);
                             })
      .def(
          "feasibility",
          [](const Recursive& self, const py::handle& sensor, const py::handle& object,
             double max_range, double half_angle, double min_range, double confidence) {
            return std::visit(
                [&](const auto& r) {
                  const FrameId a = frame_in(*r, sensor), b = frame_in(*r, object);
                  const FieldOfView fov{max_range, half_angle, min_range};
                  const auto f = unwrap(r->feasibility(a, b, fov, confidence));
                  py::dict d;
                  d["inside"] = f.feasibility.inside;
                  d["probability"] = f.feasibility.probability;
                  d["predicted"] = AT{f.predicted};
                  return d;
                },
                self.r);
          },
          py::arg("sensor"), py::arg("object"), py::arg("max_range"), py::arg("half_angle"),
          py::arg("min_range") = 0.0, py::arg("confidence") = 0.9,
          "Section 6.2, step 1: is the object inside the sensor's field of view (radians, metres) "
          "at the confidence, and with what probability")
      .def(
          "sense",
          [](Recursive& self, const py::handle& from, const py::handle& to,
             const std::vector<AT>& sensings, double gate_probability) {
            return std::visit(
                [&](auto& r) {
                  using Pose = std::decay_t<decltype(r->pose(0))>;
                  const FrameId a = frame_in(*r, from), b = frame_in(*r, to);
                  std::vector<ApproxTransform<Pose>> ats;
                  for (const auto& s : sensings) {
                    const auto* x = std::get_if<ApproxTransform<Pose>>(&s.v);
                    if (!x) throw py::value_error("a sensing's dimension is not the map's");
                    ats.push_back(*x);
                  }
                  const auto rep = unwrap(r->sense(a, b, ats, gate_probability));
                  py::dict d;
                  d["applied"] = rep.applied;
                  d["merged"] = rep.merged;
                  d["distance_squared"] = rep.gate.distance_squared;
                  d["threshold"] = rep.gate.threshold;
                  py::list each;  // each sensing's own gate (only those that pass are merged)
                  for (const auto& g : rep.each) {
                    py::dict x;
                    x["accepted"] = g.accepted;
                    x["distance_squared"] = g.distance_squared;
                    x["threshold"] = g.threshold;
                    each.append(x);
                  }
                  d["each"] = each;
                  d["observation"] = Eigen::VectorXd(rep.observation);
                  d["predicted"] = Eigen::VectorXd(rep.predicted);
                  return d;
                },
                self.r);
          },
          py::arg("frm"), py::arg("to"), py::arg("sensings"), py::arg("gate_probability") = 0.99,
          "Section 6.2, steps 2-3: gate each sensing of frm -> to against the map's prediction "
          "(χ²; 'each' says how each fared), merge those that pass, gate the merged one, update "
          "the map only if it passes")
      .def(
          "plan",
          [](const Recursive& self, const py::handle& i, const py::handle& j,
             const Eigen::MatrixXd& sensing_covariance, const py::handle& from,
             const py::handle& to, std::optional<std::vector<std::pair<double, double>>> region) {
            return std::visit(
                [&](const auto& r) {
                  using Pose = std::decay_t<decltype(r->pose(0))>;
                  constexpr int d = Pose::kDof;
                  if (sensing_covariance.rows() != d || sensing_covariance.cols() != d) {
                    throw py::value_error("the sensing covariance is " + std::to_string(d) +
                                          "x" + std::to_string(d));
                  }
                  std::optional<Polygon> poly;
                  if (region) {
                    poly.emplace();
                    for (const auto& [x, y] : *region) poly->emplace_back(x, y);
                  }
                  const auto p = unwrap(r->plan(frame_in(*r, i), frame_in(*r, j),
                                                typename Pose::Covariance(sensing_covariance),
                                                frame_in(*r, from), frame_in(*r, to), poly));
                  py::dict out;
                  out["before"] = AT{p.before};
                  out["after"] = AT{p.after};
                  if (region) {
                    out["probability_before"] = p.probability_before;
                    out["probability_after"] = p.probability_after;
                  }
                  return out;
                },
                self.r);
          },
          py::arg("i"), py::arg("j"), py::arg("sensing_covariance"), py::arg("frm"), py::arg("to"),
          py::arg("region") = py::none(),
          "Planning: relative(frm, to) now and after a proposed sensing of i -> j with this "
          "covariance (and P(to inside a convex region, in frm's frame)); the map is unchanged")
      .def_property_readonly("chi2", [](const Recursive& self) {
        return std::visit([](const auto& r) { return r->chi2(); }, self.r);
      })
      .def(
          "relinearise",
          [](Recursive& self, int max_iterations) {
            return std::visit(
                [&](auto& r) { return unwrap(r->relinearise(max_iterations)); },
                self.r);
          },
          py::arg("max_iterations") = 50,
          "Re-linearises until χ² stops decreasing (the batch optimum); returns how many times. "
          "Stopping at max_iterations without converging is not an error: stop_reason says so")
      .def_property_readonly(
          "stop_reason",
          [](const Recursive& self) {
            return std::visit(
                [](const auto& r) { return graph::word(r->estimate().reason); },
                self.r);
          },
          "'iteration limit' after a relinearise() that did not converge (the estimate is not "
          "an optimum), 'linear (solved exactly)' without angular error, else 'converged'");

  m.def("replay", &replay, py::arg("network"), py::arg("finish") = true,
        "The network's ATs in their order through a new recursive estimator (sensings through "
        "Section 6.2's gate), then, with finish, re-linearised to the optimum. Keywords: "
        "relinearise_threshold, relinearise_interval, gate");
}

}  // namespace atnet::python
