/// @file
/// @brief The JSON the tools write (`--json`, the reports of `solve --out`): a small streaming
/// writer, and the layout of a pose's mean in it.
#pragma once

#include <string>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "atnet/pose2.hpp"
#include "atnet/pose3.hpp"

namespace atnet::io {

/// A minimal JSON writer: objects, arrays, strings, numbers (non-finite numbers become null, the
/// shortest text that reads back to the same double otherwise; integers as integers).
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
  /// An integer, written as one (digits, never an exponent: 1000000, not 1e+06).
  template <class I, std::enable_if_t<std::is_integral_v<I> && !std::is_same_v<I, bool>, int> = 0>
  Json& value(I i) {
    return integer(std::to_string(i));
  }
  Json& value(bool b);
  Json& null();
  Json& numbers(const std::vector<double>& v);
  /// A matrix as an array of its rows (each an array of numbers).
  Json& rows(const Eigen::Ref<const Eigen::MatrixXd>& m);
  /// A value already written as JSON (by another Json), inserted as it is.
  Json& raw(const std::string& json);
  const std::string& str() const { return out_; }

 private:
  Json& integer(const std::string& digits);
  void comma();
  void write_string(const std::string& s);
  std::string out_;
  std::vector<bool> first_;
  bool after_key_ = false;
};

/// A pose's mean as the tools write it: x y θ (θ in degrees if asked), or x y z qx qy qz qw with
/// qw ≥ 0 (q and −q are one rotation: equal rotations are written alike).
std::vector<double> mean_list(const Pose2& p, bool degrees);
std::vector<double> mean_list(const Pose3& p, bool degrees);

/// A number for a message beside the JSON: printf's %.*g.
std::string fmt(double v, int precision = 6);

}  // namespace atnet::io
