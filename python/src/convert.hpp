// Between Python and the library: ATs and poses as numpy arrays (the CLI's JSON conventions),
// frame names from str or int, the library's Errors as atnet.Error, keyword options as the
// library's solve request.
#pragma once

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <variant>
#include <vector>

#include "atnet/approx_transform.hpp"
#include "atnet/expected.hpp"
#include "atnet/graph/options.hpp"
#include "atnet/tasks/solve_request.hpp"

namespace atnet::python {

namespace py = pybind11;

/// Raised (as atnet.Error) for every Error the library returns; carries its message.
struct LibraryError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// The value, or atnet.Error with the library's message.
template <class T>
T unwrap(Expected<T> e) {
  if (!e) throw LibraryError(e.error().message);
  return std::move(e).value();
}
inline void unwrap(const Status& s) {
  if (!s) throw LibraryError(s.message());
}

/// An AT of either dimension, as Python sees it.
struct AT {
  std::variant<AT2, AT3> v;
  int dimension() const { return v.index() == 0 ? 2 : 3; }
};

/// The mean as the CLI's JSON writes it: (x, y, θ) or (x, y, z, qx, qy, qz, qw) with qw ≥ 0.
py::array_t<double> mean_array(const Pose2& p);
py::array_t<double> mean_array(const Pose3& p);
/// An AT's mean (as mean_array) and covariance.
py::array_t<double> at_mean(const AT& a);
Eigen::MatrixXd at_covariance(const AT& a);
/// A pose from 3 or 7 numbers (the same layout); a ValueError for any other length.
std::variant<Pose2, Pose3> pose_from(const py::array_t<double>& mean);
Pose2 pose2_from(const py::array_t<double>& mean);
Pose3 pose3_from(const py::array_t<double>& mean);

/// An enumerated option's value from its word (graph/options.hpp), or a ValueError "NAME must be
/// a, b or c" with the option named as Python spells it.
template <class E>
E option_value(const char* name, const std::string& text) {
  auto v = graph::parse_option<E>(name, text);
  if (!v) throw py::value_error(v.error().message);
  return *v;
}

/// A frame name from a str, or from an int (g2o and TORO vertex ids).
std::string name_of(const py::handle& frame);

/// The ATs a robust solve left out as dicts {name line from to chi2 threshold} (the JSON key
/// outliers of atnet solve), or None when no search was asked.
py::object outliers_list(const std::optional<tasks::OutlierReport>& report);

/// The solve request the keywords ask for (atnet/tasks/solve_request.hpp: `init="chordal"`,
/// `robust_scale=2`, `outliers=True`; None is left out), read by the library's own reader, so
/// Python accepts exactly what the command line accepts. A TypeError for an unknown keyword or a
/// flag given a value (or an option True/False); a ValueError with the reader's message, the
/// options named as Python spells them, for anything it refuses.
tasks::SolveRequest solve_options(const py::kwargs& kwargs);
/// The keywords solve_options() takes, as Python spells them.
std::vector<std::string> solve_option_names();
/// Those of them that are flags (True or False).
std::vector<std::string> solve_flag_names();

void bind_algebra(py::module_& m);
void bind_network(py::module_& m);
void bind_recursive(py::module_& m);
void bind_study(py::module_& m);

}  // namespace atnet::python
