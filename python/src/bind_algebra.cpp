// The AT algebra for Python: atnet.AT, compound (⊕), reverse, merge (⊗), tail_to_tail,
// head_to_head, and the confidence regions (Appendix A).
#include <sstream>

#include "atnet/gaussian.hpp"
#include "atnet/top_view.hpp"
#include "convert.hpp"

namespace atnet::python {

namespace {

AT make_at(const py::array_t<double>& mean, const Eigen::MatrixXd& cov) {
  auto pose = pose_from(mean);
  const int n = std::holds_alternative<Pose2>(pose) ? 3 : 6;
  if (cov.rows() != n || cov.cols() != n) {
    throw py::value_error("the covariance of a " + std::to_string(n == 3 ? 2 : 3) + "-D AT is " +
                          std::to_string(n) + "x" + std::to_string(n) + ", not " +
                          std::to_string(cov.rows()) + "x" + std::to_string(cov.cols()));
  }
  if (!cov.allFinite()) throw py::value_error("the covariance is not finite");
  if ((cov - cov.transpose()).norm() > 1e-9 * (1.0 + cov.norm())) {
    throw py::value_error("the covariance is not symmetric");
  }
  if (auto* p2 = std::get_if<Pose2>(&pose)) return AT{AT2{*p2, cov}};
  return AT{AT3{std::get<Pose3>(pose), cov}};
}

// Applies f to two ATs of the same dimension.
template <class F>
AT binary(const AT& a, const AT& b, const char* what, F&& f) {
  if (a.dimension() != b.dimension()) {
    throw py::value_error(std::string(what) + " needs two ATs of one dimension");
  }
  return std::visit(
      [&](const auto& x) -> AT {
        using T = std::decay_t<decltype(x)>;
        return AT{f(x, std::get<T>(b.v))};
      },
      a.v);
}

template <class T>
T finite(T a, const std::string& operation) {
  return unwrap(finite_or_error(std::move(a), operation));
}

py::dict ellipse_of(const AT& a, double confidence) {
  if (!(confidence > 0.0 && confidence < 1.0)) throw py::value_error("confidence is in (0, 1)");
  return std::visit(
      [&](const auto& x) {
        const Ellipse e = position_ellipse(x, confidence);
        py::dict d;
        d["center"] = e.center;
        d["half_major"] = e.half_major;
        d["half_minor"] = e.half_minor;
        d["angle"] = e.angle;
        d["confidence"] = e.confidence;
        return d;
      },
      a.v);
}

py::dict ellipsoid_of(const AT& a, double confidence) {
  if (!(confidence > 0.0 && confidence < 1.0)) throw py::value_error("confidence is in (0, 1)");
  const auto* x = std::get_if<AT3>(&a.v);
  if (!x) throw py::value_error("error_ellipsoid() is for 3-D ATs; error_ellipse() for 2-D");
  const Ellipsoid e = error_ellipsoid(x->mean.t, x->cov.topLeftCorner<3, 3>(), confidence);
  py::dict d;
  d["center"] = e.center;
  d["half_axes"] = e.half_axes;
  d["axes"] = e.axes;
  d["confidence"] = e.confidence;
  return d;
}

}  // namespace

void bind_algebra(py::module_& m) {
  py::class_<AT>(m, "AT",
                 "An approximate transformation: the pose of a frame relative to another, with "
                 "its covariance (the paper's parent-frame convention)")
      .def(py::init(&make_at), py::arg("mean"), py::arg("covariance"),
           "mean: (x, y, theta) or (x, y, z, qx, qy, qz, qw); covariance: 3x3 or 6x6")
      .def_property_readonly("mean", &at_mean)
      .def_property_readonly("covariance", &at_covariance)
      .def_property_readonly("dimension", &AT::dimension)
      .def_property_readonly("sigma",
                             [](const AT& a) {
                               return std::visit(
                                   [](const auto& x) {
                                     return Eigen::VectorXd(x.cov.diagonal().cwiseMax(0.0).cwiseSqrt());
                                   },
                                   a.v);
                             })
      .def("__repr__", [](const AT& a) {
        std::ostringstream s;
        s << "atnet.AT(mean=" << py::repr(at_mean(a)).cast<std::string>()
          << ", dimension=" << a.dimension() << ")";
        return s.str();
      });

  m.def(
      "compound",
      [](const AT& a, const AT& b) {
        return binary(a, b, "compound", [](const auto& x, const auto& y) {
          return finite(compound(x, y), "compounding");
        });
      },
      py::arg("a"), py::arg("b"), "a ⊕ b (Eqs. 1-4): b's frame relative to a's parent");
  m.def(
      "reverse",
      [](const AT& a) {
        return std::visit([](const auto& x) { return AT{finite(reverse(x), "reversing")}; }, a.v);
      },
      py::arg("a"), "a^R (Eqs. 5-7): the parent frame seen from a's frame");
  m.def(
      "merge",
      [](const AT& a, const AT& b, double exact_tolerance) {
        return binary(a, b, "merge", [&](const auto& x, const auto& y) {
          return unwrap(merge(x, y, exact_tolerance));
        });
      },
      py::arg("a"), py::arg("b"), py::arg("exact_tolerance") = 1e-9,
      "a ⊗ b (Eqs. 8-10): the fusion of two independent estimates of one relation");
  m.def(
      "tail_to_tail",
      [](const AT& a, const AT& b) {
        return binary(a, b, "tail_to_tail", [](const auto& x, const auto& y) {
          return finite(tail_to_tail(x, y), "compounding");
        });
      },
      py::arg("a"), py::arg("b"), "a^R ⊕ b");
  m.def(
      "head_to_head",
      [](const AT& a, const AT& b) {
        return binary(a, b, "head_to_head", [](const auto& x, const auto& y) {
          return finite(head_to_head(x, y), "compounding");
        });
      },
      py::arg("a"), py::arg("b"), "a ⊕ b^R");
  m.def("error_ellipse", &ellipse_of, py::arg("a"), py::arg("confidence") = 0.9,
        "The position's confidence ellipse (x-y): center, half_major, half_minor, angle");
  m.def("error_ellipsoid", &ellipsoid_of, py::arg("a"), py::arg("confidence") = 0.9,
        "A 3-D AT's position ellipsoid: center, half_axes (descending), axes (columns)");
}

}  // namespace atnet::python
