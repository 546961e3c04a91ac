#include "report.hpp"

#include <cmath>
#include <cstdio>

#include "atnet/angle.hpp"

namespace atnet::cli {

using atnet::Pose2;
using atnet::Pose3;

namespace {

// Which tangent components are angles, and their names.
template <class Pose>
std::vector<std::pair<const char*, bool>> components() {
  if constexpr (Pose::kDof == 3) {
    return {{"x", false}, {"y", false}, {"θ", true}};
  } else {
    return {{"x", false}, {"y", false}, {"z", false}, {"φx", true}, {"φy", true}, {"φz", true}};
  }
}

}  // namespace

template <class Pose>
std::string describe(const atnet::ApproxTransform<Pose>& a, const PrintOptions& o,
                     const std::string& ind) {
  const auto comps = components<Pose>();
  const auto m = mean_list(a.mean, o.degrees);
  const char* unit = o.degrees ? "°" : " rad";
  std::string s = ind + "mean  ";
  if constexpr (Pose::kDof == 3) {
    s += " x " + fmt(m[0]) + "  y " + fmt(m[1]) + "  θ " + fmt(m[2]) + unit + "\n";
  } else {
    s += " x " + fmt(m[0]) + "  y " + fmt(m[1]) + "  z " + fmt(m[2]) + "  q (x y z w) (" +
         fmt(m[3]) + ", " + fmt(m[4]) + ", " + fmt(m[5]) + ", " + fmt(m[6]) + ")\n";
  }
  s += ind + "sigma ";
  for (int i = 0; i < Pose::kDof; ++i) {
    double sd = std::sqrt(std::max(a.cov(i, i), 0.0));
    if (comps[i].second && o.degrees) sd = atnet::rad_to_deg(sd);
    s += std::string(" ") + comps[i].first + " " + fmt(sd, 4) + (comps[i].second ? unit : "");
  }
  s +=
      "\n" + ind + "covariance (" + (Pose::kDof == 3 ? "x y θ" : "x y z φx φy φz") + ", radians)\n";
  for (int i = 0; i < Pose::kDof; ++i) {
    s += ind + "   ";
    for (int j = 0; j < Pose::kDof; ++j) {
      char buf[32];
      std::snprintf(buf, sizeof buf, " %12.5g", a.cov(i, j));
      s += buf;
    }
    s += "\n";
  }
  const atnet::Ellipse e = position_ellipse(a, o.confidence);
  const double ang = o.degrees ? atnet::rad_to_deg(e.angle) : e.angle;
  s += ind + fmt(100 * o.confidence, 4) + "% ellipse" + (Pose::kDof == 3 ? "" : " (top view)") +
       ": half-axes " + fmt(e.half_major, 4) + " × " + fmt(e.half_minor, 4) + ", major axis at " +
       fmt(ang, 4) + unit + "\n";
  return s;
}


template <class Pose>
std::string describe_first_order_test(const atnet::FirstOrderTest<Pose>& t) {
  std::string out = "first order against the " + std::to_string(t.samples) + " samples, in all " +
                    std::to_string(Pose::kDof) + " dimensions: " +
                    (t.passed() ? "it describes them" : "it does not") + "\n";
  out += "  samples inside the first-order";
  for (size_t k = 0; k < t.probabilities.size(); ++k) {
    out += (k ? " /" : "") + std::string(" ") + fmt(100 * t.probabilities[k], 3) + "%";
  }
  out += " regions:";
  for (size_t k = 0; k < t.coverage.size(); ++k) {
    out += (k ? " /" : "") + std::string(" ") + fmt(100 * t.coverage[k], 3) + "%";
  }
  out += "; mean NEES " + fmt(t.mean_nees, 3) + " (" + std::to_string(Pose::kDof) +
         " if first order is right)\n";
  for (const auto& f : t.failures) out += "  fails: " + f + "\n";
  if (!t.passed()) {
    out += "  the sampled covariance (the better answer here):\n";
    for (int r = 0; r < Pose::kDof; ++r) {
      out += "   ";
      for (int c = 0; c < Pose::kDof; ++c) out += " " + fmt(t.sampled_covariance(r, c), 6);
      out += "\n";
    }
  }
  return out;
}


template std::string describe_first_order_test(const atnet::FirstOrderTest<atnet::Pose2>&);
template std::string describe_first_order_test(const atnet::FirstOrderTest<atnet::Pose3>&);
template std::string describe(const atnet::AT2&, const PrintOptions&, const std::string&);
template std::string describe(const atnet::AT3&, const PrintOptions&, const std::string&);

}  // namespace atnet::cli
