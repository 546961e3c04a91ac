// Printing ATs for people (text) and scripts (JSON).
#pragma once

#include <string>
#include <vector>

#include "atnet/approx_transform.hpp"
#include "atnet/first_order_test.hpp"
#include "atnet/gaussian.hpp"

namespace atnet::cli {

/// A minimal JSON writer: objects, arrays, strings, numbers (non-finite numbers become null).
class Json {
 public:
  Json& begin_object();
  Json& end_object();
  Json& begin_array();
  Json& end_array();
  Json& key(const std::string& k);
  Json& value(const std::string& s);
  Json& value(const char* s) { return value(std::string(s)); }
  Json& value(double d);
  Json& value(int i) { return value(static_cast<double>(i)); }
  Json& value(bool b);
  Json& null();
  Json& numbers(const std::vector<double>& v);
  /// A value already written as JSON (by another Json), inserted as it is.
  Json& raw(const std::string& json);
  const std::string& str() const { return out_; }

 private:
  void comma();
  void write_string(const std::string& s);
  std::string out_;
  std::vector<bool> first_;
  bool after_key_ = false;
};

struct PrintOptions {
  bool degrees = false;
  double confidence = 0.9;
};

/// The mean as a list: x y θ, or x y z qx qy qz qw.
template <class Pose>
std::vector<double> mean_list(const Pose& p, bool degrees);

/// Text block for an AT: mean, standard deviations, covariance, ellipse.
template <class Pose>
std::string describe(const atnet::ApproxTransform<Pose>& a, const PrintOptions& o,
                     const std::string& indent = "  ");

/// Adds "mean", "covariance", "sigma" and "ellipse" keys for an AT to an open JSON object.
template <class Pose>
void json_at(Json& j, const atnet::ApproxTransform<Pose>& a, const PrintOptions& o);

/// The pose's position in the x-y plane (3-D: the top view).
template <class Pose>
Eigen::Vector2d planar_position(const Pose& p) {
  return p.translation().template head<2>();
}

/// The position ellipse (2-D: x, y; 3-D: the top view's x, y) at the confidence.
template <class Pose>
atnet::Ellipse position_ellipse(const atnet::ApproxTransform<Pose>& a, double confidence);

std::string fmt(double v, int precision = 6);

/// Text of the full-dimensional first-order test (first_order_test.hpp): the verdict, the share
/// of samples in the first-order regions, the mean NEES, and where it fails what failed with the
/// sampled covariance (the better answer).
template <class Pose>
std::string describe_first_order_test(const atnet::FirstOrderTest<Pose>& t);
/// A "first_order_test" key: {passed failures coverage{50 90 95 99} mean_nees ks_distance
/// variance_ratio sampled_covariance}.
template <class Pose>
void json_first_order_test(Json& j, const atnet::FirstOrderTest<Pose>& t);

}  // namespace atnet::cli
