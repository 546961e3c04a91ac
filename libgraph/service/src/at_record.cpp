#include "at_record.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>

#include "atnet/covariance.hpp"
#include "atnet/io/json.hpp"

namespace atnet::service::detail {

namespace {

Expected<std::string> text_field(const nlohmann::json& j, const char* key, const std::string& where,
                                 bool required) {
  auto it = j.find(key);
  if (it == j.end()) {
    if (required) return Error{where + ": no \"" + key + "\""};
    return std::string();
  }
  if (!it->is_string()) return Error{where + ": \"" + key + "\" must be a string"};
  std::string s = it->get<std::string>();
  if (required && s.empty()) return Error{where + ": \"" + key + "\" is empty"};
  for (unsigned char c : s) {
    if (c < 0x20 || c == ' ') return Error{where + ": \"" + key + "\" has a space or control character"};
  }
  return s;
}

Expected<double> number(const nlohmann::json& v, const std::string& what, double limit = 1e9) {
  if (!v.is_number()) return Error{what + " is not a number"};
  const double d = v.get<double>();
  if (!std::isfinite(d)) return Error{what + " is not finite"};
  if (std::abs(d) > limit) return Error{what + " is " + io::fmt(d) + ", past ±" + io::fmt(limit)};
  return d;
}

// A request's covariance: finite, symmetric, positive definite, and of a scale the estimators
// can take (eigenvalues up to 1e12, a condition number up to 1e15: past them the information
// overflows or the factor loses every digit, and every later solve of the map would fail).
Status checked_covariance(const Eigen::MatrixXd& C, const std::string& where) {
  if (Status s = check_covariance(C); !s) return Error{where + ": " + s.message()};
  const Eigen::VectorXd ev = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(C, Eigen::EigenvaluesOnly).eigenvalues();
  const double lo = ev.minCoeff(), hi = ev.maxCoeff();
  if (!(lo > 0)) {
    return Error{where + ": the covariance is not positive definite (its smallest eigenvalue is " +
                 io::fmt(lo) + ")"};
  }
  if (hi > 1e12 || lo < 1e-15 * hi) {
    return Error{where + ": the covariance's eigenvalues run from " + io::fmt(lo) + " to " + io::fmt(hi) +
                 ": at most 1e12, and a condition number of at most 1e15"};
  }
  return {};
}

}  // namespace

template <class Pose>
Expected<AtRecord<Pose>> read_at_record(const nlohmann::json& j, const std::string& where) {
  constexpr int d = Pose::kDof;
  constexpr int m = d == 3 ? 3 : 7;
  if (!j.is_object()) return Error{where + ": an AT is an object {name from to mean covariance}"};
  for (const auto& [k, v] : j.items()) {
    if (k != "name" && k != "from" && k != "to" && k != "mean" && k != "covariance" && k != "gate" &&
        k != "range_bearing")
      return Error{where + ": unknown key \"" + k +
                   "\" (an AT has name from to mean covariance gate; a range-bearing sensing "
                   "range_bearing instead of mean)"};
  }
  AtRecord<Pose> r;
  auto name = text_field(j, "name", where, false);
  if (!name) return name.error();
  auto from = text_field(j, "from", where, true);
  if (!from) return from.error();
  auto to = text_field(j, "to", where, true);
  if (!to) return to.error();
  r.name = *name, r.from = *from, r.to = *to;
  if (r.from == r.to) return Error{where + ": \"from\" and \"to\" are the same frame"};
  if (auto g = j.find("gate"); g != j.end()) {
    if (!g->is_boolean()) return Error{where + ": \"gate\" must be true or false"};
    r.gate = g->get<bool>();
  }
  // (reads a covariance of n rows into C, checked)
  auto covariance = [&](int n, Eigen::MatrixXd& C) -> Status {
    auto cov = j.find("covariance");
    if (cov == j.end()) return Error{where + ": no \"covariance\""};
    const std::string shape = where + ": \"covariance\" must be " + std::to_string(n) + " rows of " +
                              std::to_string(n) + " numbers";
    if (!cov->is_array() || cov->size() != static_cast<std::size_t>(n)) return Error{shape};
    C.resize(n, n);
    for (int a = 0; a < n; ++a) {
      const auto& row = (*cov)[a];
      if (!row.is_array() || row.size() != static_cast<std::size_t>(n)) return Error{shape};
      for (int b = 0; b < n; ++b) {
        auto x = number(row[b], where + ": covariance[" + std::to_string(a) + "][" + std::to_string(b) + "]",
                        std::numeric_limits<double>::max());  // (its scale is judged whole, below)
        if (!x) return Error{x.error().message};
        C(a, b) = *x;
      }
    }
    return checked_covariance(C, where);
  };
  if (auto z = j.find("range_bearing"); z != j.end()) {
    constexpr int p = d == 3 ? 2 : 3;
    if (j.contains("mean")) return Error{where + ": a range-bearing sensing has no \"mean\""};
    if (!z->is_array() || z->size() != p) {
      return Error{where + ": \"range_bearing\" must be a list of " + std::to_string(p) + " numbers (" +
                   (d == 3 ? "range, bearing" : "range, azimuth, elevation") + "; radians)"};
    }
    r.polar = true;
    r.z.resize(p);
    for (int k = 0; k < p; ++k) {
      auto x = number((*z)[k], where + ": range_bearing[" + std::to_string(k) + "]", k ? 1e6 : 1e9);
      if (!x) return x.error();
      r.z(k) = *x;
    }
    if (!(r.z(0) > 0)) return Error{where + ": the range must be positive"};
    if (Status s = covariance(p, r.z_cov); !s) return Error{s.message()};
    return r;
  }
  auto mean = j.find("mean");
  if (mean == j.end()) return Error{where + ": no \"mean\" (nor \"range_bearing\")"};
  if (!mean->is_array() || mean->size() != m) {
    return Error{where + ": \"mean\" must be a list of " + std::to_string(m) + " numbers (" +
                 (d == 3 ? "x y theta, radians" : "x y z qx qy qz qw") + ")"};
  }
  double v[7];
  for (int k = 0; k < m; ++k) {
    // (angles past a million radians have lost their digits to wrapping)
    auto x = number((*mean)[k], where + ": mean[" + std::to_string(k) + "]", d == 3 && k == 2 ? 1e6 : 1e9);
    if (!x) return x.error();
    v[k] = *x;
  }
  if constexpr (d == 3) {
    r.at.mean = Pose(v[0], v[1], v[2]);
  } else {
    const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    if (std::abs(q.norm() - 1.0) > 1e-6) {
      return Error{where + ": the mean's quaternion (qx qy qz qw) has norm " +
                   io::fmt(q.norm(), 10) + ", not 1"};
    }
    r.at.mean = Pose(Eigen::Vector3d(v[0], v[1], v[2]), q);
  }
  Eigen::MatrixXd C;
  if (Status s = covariance(d, C); !s) return Error{s.message()};
  r.at.cov = C;
  return r;
}

template <class Pose>
std::string at_record_json(const AtRecord<Pose>& r) {
  io::Json j;
  j.begin_object().key("name").value(r.name).key("from").value(r.from).key("to").value(r.to);
  if (r.polar) {
    j.key("range_bearing").numbers(std::vector<double>(r.z.data(), r.z.data() + r.z.size()));
    j.key("covariance").rows(r.z_cov).key("gate").value(r.gate);
    return j.end_object().str();
  }
  std::vector<double> mean;
  if constexpr (Pose::kDof == 3) {
    mean = {r.at.mean.x, r.at.mean.y, r.at.mean.theta()};
  } else {
    const auto& q = r.at.mean.q;
    mean = {r.at.mean.t.x(), r.at.mean.t.y(), r.at.mean.t.z(), q.x(), q.y(), q.z(), q.w()};
  }
  j.key("mean").numbers(mean).key("covariance").rows(r.at.cov).key("gate").value(r.gate);
  return j.end_object().str();
}

template Expected<AtRecord<Pose2>> read_at_record(const nlohmann::json&, const std::string&);
template Expected<AtRecord<Pose3>> read_at_record(const nlohmann::json&, const std::string&);
template std::string at_record_json(const AtRecord<Pose2>&);
template std::string at_record_json(const AtRecord<Pose3>&);

}  // namespace atnet::service::detail
