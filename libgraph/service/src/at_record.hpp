// Internal to the map service: an AT as a request (and the journal) gives it,
// {"name", "from", "to", "mean", "covariance", "gate"}, or a range-bearing sensing
// {"name", "from", "to", "range_bearing", "covariance", "gate"}, read with its problems named.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "atnet/approx_transform.hpp"
#include "atnet/expected.hpp"

namespace atnet::service::detail {

template <class Pose>
struct AtRecord {
  std::string name;  ///< may be empty: the map names it
  std::string from, to;
  ApproxTransform<Pose> at;
  /// Between known frames: through the χ² gate (a sensing) when true, else a measurement taken
  /// as it is.
  bool gate = true;
  /// A range-bearing sensing of `to`'s origin from `from` (atnet/polar.hpp: range, bearing in
  /// 2-D; range, azimuth, elevation in 3-D) instead of an AT: `at` unused.
  bool polar = false;
  Eigen::VectorXd z;
  Eigen::MatrixXd z_cov;
};

/// `where` names the record in messages ("AT 3 of the request"). The mean is x y θ (radians) in
/// 2-D, x y z qx qy qz qw in 3-D (a unit quaternion, to 1e-6); range_bearing is range, bearing
/// (2-D) or range, azimuth, elevation (3-D), radians, with a positive range; the covariance a
/// list of rows (3 or 6 for an AT, 2 or 3 for a range-bearing sensing), finite, symmetric and
/// positive definite.
template <class Pose>
Expected<AtRecord<Pose>> read_at_record(const nlohmann::json& j, const std::string& where);

/// The record as one line of JSON (the journal's), read back by read_at_record to the same
/// numbers (every double written in its shortest exact form).
template <class Pose>
std::string at_record_json(const AtRecord<Pose>& r);

}  // namespace atnet::service::detail
