// Internal to the map service: an AT as a request (and the journal) gives it,
// {"name", "from", "to", "mean", "covariance", "gate"}, read with its problems named.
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
};

/// `where` names the record in messages ("AT 3 of the request"). The mean is x y θ (radians) in
/// 2-D, x y z qx qy qz qw in 3-D (a unit quaternion, to 1e-6); the covariance a list of rows (3
/// or 6), finite, symmetric and positive definite.
template <class Pose>
Expected<AtRecord<Pose>> read_at_record(const nlohmann::json& j, const std::string& where);

/// The record as one line of JSON (the journal's), read back by read_at_record to the same
/// numbers (every double written in its shortest exact form).
template <class Pose>
std::string at_record_json(const AtRecord<Pose>& r);

}  // namespace atnet::service::detail
