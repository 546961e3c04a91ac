#include "convert.hpp"

#include <cctype>
#include <set>

#include "args.hpp"
#include "report.hpp"

namespace atnet::python {

namespace {

py::array_t<double> array_of(const std::vector<double>& v) {
  py::array_t<double> a(static_cast<py::ssize_t>(v.size()));
  auto w = a.mutable_unchecked<1>();
  for (size_t k = 0; k < v.size(); ++k) w(static_cast<py::ssize_t>(k)) = v[k];
  return a;
}

std::vector<double> numbers_of(const py::array_t<double>& mean) {
  if (mean.ndim() != 1) throw py::value_error("a mean is a 1-D array of 3 or 7 numbers");
  std::vector<double> v(static_cast<size_t>(mean.shape(0)));
  auto r = mean.unchecked<1>();
  for (size_t k = 0; k < v.size(); ++k) v[k] = r(static_cast<py::ssize_t>(k));
  return v;
}

}  // namespace

py::array_t<double> mean_array(const Pose2& p) { return array_of(cli::mean_list(p, false)); }
py::array_t<double> mean_array(const Pose3& p) { return array_of(cli::mean_list(p, false)); }

py::array_t<double> at_mean(const AT& a) {
  return std::visit([](const auto& x) { return mean_array(x.mean); }, a.v);
}

Eigen::MatrixXd at_covariance(const AT& a) {
  return std::visit([](const auto& x) { return Eigen::MatrixXd(x.cov); }, a.v);
}

std::variant<Pose2, Pose3> pose_from(const py::array_t<double>& mean) {
  const auto v = numbers_of(mean);
  if (v.size() == 3) return Pose2(v[0], v[1], v[2]);
  if (v.size() == 7) {
    const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    if (!(q.norm() > 1e-12)) throw py::value_error("the quaternion (qx qy qz qw) is zero");
    return Pose3(Eigen::Vector3d(v[0], v[1], v[2]), q);
  }
  throw py::value_error("a mean has 3 numbers (x y theta) or 7 (x y z qx qy qz qw), not " +
                        std::to_string(v.size()));
}

Pose2 pose2_from(const py::array_t<double>& mean) {
  auto p = pose_from(mean);
  if (auto* q = std::get_if<Pose2>(&p)) return *q;
  throw py::value_error("a 2-D pose has 3 numbers (x y theta)");
}

Pose3 pose3_from(const py::array_t<double>& mean) {
  auto p = pose_from(mean);
  if (auto* q = std::get_if<Pose3>(&p)) return *q;
  throw py::value_error("a 3-D pose has 7 numbers (x y z qx qy qz qw)");
}

std::string name_of(const py::handle& frame) {
  if (py::isinstance<py::str>(frame)) return frame.cast<std::string>();
  if (py::isinstance<py::int_>(frame) && !py::isinstance<py::bool_>(frame)) {
    return std::to_string(frame.cast<long long>());
  }
  throw py::type_error("a frame is named by a str (or an int for g2o and TORO ids)");
}

std::string pythonic(std::string message) {
  // "--robust-scale" → "robust_scale"
  std::string out;
  for (size_t k = 0; k < message.size(); ++k) {
    if (message.compare(k, 2, "--") == 0 && k + 2 < message.size() &&
        std::isalpha(static_cast<unsigned char>(message[k + 2]))) {
      k += 2;
      while (k < message.size() &&
             (std::isalnum(static_cast<unsigned char>(message[k])) || message[k] == '-')) {
        out += message[k] == '-' ? '_' : message[k];
        ++k;
      }
      --k;
    } else {
      out += message[k];
    }
  }
  return out;
}

std::vector<std::string> as_arguments(const py::kwargs& kwargs,
                                      const std::vector<std::string>& known) {
  std::vector<std::string> argv;
  for (const auto& [key, value] : kwargs) {
    std::string name = key.cast<std::string>();
    bool ok = false;
    for (const auto& k : known) ok = ok || k == name;
    if (!ok) {
      std::string list;
      for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
      throw py::type_error("unknown option '" + name + "' (options: " + list + ")");
    }
    if (value.is_none()) continue;
    // The command line's flags take True or False (numpy's bool too), every other option a value.
    static const std::set<std::string> flags = cli::with_solve_flags({});
    std::string dashed = name;
    for (auto& c : dashed) c = c == '_' ? '-' : c;
    const bool flag = flags.count(dashed) > 0;
    const bool boolean = py::isinstance<py::bool_>(value) ||
                         py::str(py::type::of(value)).cast<std::string>().find("numpy.bool") !=
                             std::string::npos;
    if (boolean != flag) {
      throw py::type_error(flag ? "option '" + name + "' is True or False"
                                : "option '" + name + "' takes a value, not True/False");
    }
    for (auto& c : name) c = c == '_' ? '-' : c;
    if (flag) {
      if (value.attr("__bool__")().cast<bool>()) argv.push_back("--" + name);
      continue;
    }
    argv.push_back("--" + name);
    argv.push_back(py::str(value).cast<std::string>());
  }
  return argv;
}

cli::SolveOptions solve_options(const py::kwargs& kwargs) {
  static const std::vector<std::string> known = {
      "backend", "init", "algorithm", "robust", "robust_scale", "max_iterations",
      "reference", "relinearise_threshold", "relinearise_interval", "gate", "outliers",
      "suspect_odometry", "outlier_quantile", "outlier_noise"};
  cli::Args a(as_arguments(kwargs, known), cli::with_solve_flags({}),
              cli::with_outlier_options(cli::with_solve_options({})));
  cli::SolveOptions s;
  std::string error;
  if (!a.ok()) throw py::value_error(pythonic(a.error()));
  if (!cli::read_solve_options(a, s, error)) throw py::value_error(pythonic(error));
  if (!a.ok()) throw py::value_error(pythonic(a.error()));
  return s;
}

}  // namespace atnet::python
