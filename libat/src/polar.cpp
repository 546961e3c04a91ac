#include "atnet/polar.hpp"

#include <cmath>

namespace atnet {

AT2 polar_to_cartesian(const PolarReading& z, Eigen::Matrix3d* J_out) {
  const double c = std::cos(z.bearing), s = std::sin(z.bearing);
  Eigen::Matrix3d J;
  J << c, -z.range * s, 0.0, s, z.range * c, 0.0, 0.0, 0.0, 1.0;
  AT2 r;
  r.mean = Pose2(z.range * c, z.range * s, z.heading);
  r.cov = J * z.cov * J.transpose();
  if (J_out) *J_out = J;
  return r;
}

UncertainPoint3 spherical_to_cartesian(const SphericalReading& z, Eigen::Matrix3d* J_out) {
  const double ca = std::cos(z.azimuth), sa = std::sin(z.azimuth);
  const double ce = std::cos(z.elevation), se = std::sin(z.elevation);
  const double r = z.range;
  Eigen::Matrix3d J;
  J << ce * ca, -r * ce * sa, -r * se * ca,  //
      ce * sa, r * ce * ca, -r * se * sa,    //
      se, 0.0, r * ce;
  UncertainPoint3 p;
  p.mean = r * Eigen::Vector3d(ce * ca, ce * sa, se);
  p.cov = J * z.cov * J.transpose();
  if (J_out) *J_out = J;
  return p;
}

Eigen::VectorXd polar_of(const Eigen::VectorXd& t, Eigen::MatrixXd* H) {
  if (t.size() == 2) {
    const double r2 = t.squaredNorm(), r = std::sqrt(r2);
    if (H) {
      H->resize(2, 2);
      *H << t.x() / r, t.y() / r, -t.y() / r2, t.x() / r2;
    }
    return Eigen::Vector2d(r, std::atan2(t.y(), t.x()));
  }
  const double rho2 = t.x() * t.x() + t.y() * t.y(), rho = std::sqrt(rho2);
  const double r2 = rho2 + t.z() * t.z(), r = std::sqrt(r2);
  if (H) {
    H->resize(3, 3);
    *H << t.x() / r, t.y() / r, t.z() / r,  //
        -t.y() / rho2, t.x() / rho2, 0.0,   //
        -t.x() * t.z() / (r2 * rho), -t.y() * t.z() / (r2 * rho), rho / r2;
  }
  return Eigen::Vector3d(r, std::atan2(t.y(), t.x()), std::atan2(t.z(), rho));
}

}  // namespace atnet
