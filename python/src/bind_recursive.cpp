// The recursive (information-form Kalman) estimator for Python: atnet.Recursive(dimension), one
// AT at a time as a robot adds them, or Network.recursive(...) to replay a log in its order.
#include <memory>

#include "atnet/graph/recursive.hpp"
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

const char* kind_name(graph::StepKind k) {
  switch (k) {
    case graph::StepKind::kMotion:
      return "motion";
    case graph::StepKind::kMeasurement:
      return "measurement";
    case graph::StepKind::kRejected:
      return "rejected";
  }
  return "?";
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
                  graph::StepReport s;
                  {
                    py::gil_scoped_release unlocked;
                    s = unwrap(r->add(name, a, b, *x));
                  }
                  py::dict d;
                  d["kind"] = kind_name(s.kind);
                  d["relinearisations"] = s.relinearisations;
                  d["reordered"] = s.reordered;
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
                  py::gil_scoped_release unlocked;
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
                                   [](const auto& r) {
                                     std::vector<std::string> names;
                                     for (const auto& f : r->network().frames()) names.push_back(f.name);
                                     return names;
                                   },
                                   self.r);
                             })
      .def_property_readonly("chi2", [](const Recursive& self) {
        return std::visit([](const auto& r) { return r->chi2(); }, self.r);
      })
      .def(
          "relinearise",
          [](Recursive& self, int max_iterations) {
            return std::visit(
                [&](auto& r) {
                  py::gil_scoped_release unlocked;
                  return unwrap(r->relinearise(max_iterations));
                },
                self.r);
          },
          py::arg("max_iterations") = 50,
          "Re-linearises until χ² stops decreasing (the batch optimum); returns how many times");

  m.def("replay", &replay, py::arg("network"), py::arg("finish") = true,
        "The network's ATs in their order through a new recursive estimator (sensings through "
        "Section 6.2's gate), then, with finish, re-linearised to the optimum. Keywords: "
        "relinearise_threshold, relinearise_interval, gate");
}

}  // namespace atnet::python
