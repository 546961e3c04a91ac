#include "convert.hpp"

#include <set>

#include "atnet/io/json.hpp"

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

py::array_t<double> mean_array(const Pose2& p) { return array_of(io::mean_list(p, false)); }
py::array_t<double> mean_array(const Pose3& p) { return array_of(io::mean_list(p, false)); }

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

namespace {

// "robust-scale" → "robust_scale"
std::string pythonic(std::string name) {
  for (auto& c : name) c = c == '-' ? '_' : c;
  return name;
}

}  // namespace

py::object outliers_list(const std::optional<tasks::OutlierReport>& report) {
  if (!report) return py::none();
  py::list out;
  for (const auto& o : report->rejected) {
    py::dict d;
    d["name"] = o.name, d["line"] = o.line, d["from"] = o.from, d["to"] = o.to;
    d["chi2"] = o.chi2, d["threshold"] = o.threshold;
    out.append(d);
  }
  return out;
}

std::vector<std::string> solve_option_names() {
  std::vector<std::string> out;
  for (const auto* list : {&tasks::request_options(), &tasks::request_flags(),
                           &tasks::outlier_search_options()}) {
    for (const auto& n : *list) out.push_back(pythonic(n));
  }
  return out;
}

std::vector<std::string> solve_flag_names() {
  std::vector<std::string> out;
  for (const auto& n : tasks::request_flags()) out.push_back(pythonic(n));
  return out;
}

tasks::SolveRequest solve_options(const py::kwargs& kwargs) {
  static const std::vector<std::string> known = solve_option_names();
  static const std::vector<std::string> flag_list = solve_flag_names();
  const std::set<std::string> flags(flag_list.begin(), flag_list.end());
  for (const auto& [key, value] : kwargs) {
    const std::string name = key.cast<std::string>();
    bool ok = false;
    for (const auto& k : known) ok = ok || k == name;
    if (!ok) {
      std::string list;
      for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
      throw py::type_error("unknown option '" + name + "' (options: " + list + ")");
    }
    if (value.is_none()) continue;
    // Flags take True or False (numpy's bool too), every other option a value.
    const bool flag = flags.count(name) > 0;
    const bool boolean = py::isinstance<py::bool_>(value) ||
                         py::str(py::type::of(value)).cast<std::string>().find("numpy.bool") !=
                             std::string::npos;
    if (boolean != flag) {
      throw py::type_error(flag ? "option '" + name + "' is True or False"
                                : "option '" + name + "' takes a value, not True/False");
    }
  }
  auto given_value = [&kwargs](const std::string& name) -> py::object {
    const std::string key = pythonic(name);
    if (!kwargs.contains(key)) return py::none();
    return kwargs[key.c_str()];
  };
  tasks::GivenOptions given;
  given.text = [&](const std::string& name) -> std::optional<std::string> {
    py::object v = given_value(name);
    if (v.is_none()) return std::nullopt;
    return py::str(v).cast<std::string>();
  };
  given.flag = [&](const std::string& name) {
    py::object v = given_value(name);
    return !v.is_none() && v.attr("__bool__")().cast<bool>();
  };
  given.spelled = pythonic;
  auto r = tasks::read_solve_request(given);
  if (!r) throw py::value_error(r.error().message);
  return std::move(r).value();
}

}  // namespace atnet::python
