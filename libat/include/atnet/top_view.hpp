/// @file
/// @brief An AT seen from above: its position in the x-y plane and that position's confidence
/// ellipse (Appendix A), for both dimensions (3-D: the top view, z and the rotation marginalised).
#pragma once

#include <Eigen/Core>

#include "atnet/approx_transform.hpp"
#include "atnet/gaussian.hpp"

namespace atnet {

/// The pose's position in the x-y plane (3-D: the top view).
template <class Pose>
Eigen::Vector2d planar_position(const Pose& p) {
  return p.translation().template head<2>();
}

/// The position's error ellipse at the confidence: the x-y block of the AT's covariance (the
/// marginal of the position, since the translation leads the tangent order in both dimensions).
template <class Pose>
Ellipse position_ellipse(const ApproxTransform<Pose>& a, double confidence) {
  return error_ellipse(planar_position(a.mean), a.cov.template topLeftCorner<2, 2>(), confidence);
}

}  // namespace atnet
