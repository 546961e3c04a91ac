#include "at/pose2.hpp"

#include <cmath>

namespace at {

Eigen::Matrix2d Pose2::rotation() const {
  const double c = std::cos(theta), s = std::sin(theta);
  Eigen::Matrix2d R;
  R << c, -s, s, c;
  return R;
}

Eigen::Vector2d Pose2::transform(const Eigen::Vector2d& p) const {
  const double c = std::cos(theta), s = std::sin(theta);
  return {c * p.x() - s * p.y() + x, s * p.x() + c * p.y() + y};
}

Pose2 compose(const Pose2& a, const Pose2& b, Pose2::Jacobian* J_a, Pose2::Jacobian* J_b) {
  const double c = std::cos(a.theta), s = std::sin(a.theta);
  // Eq. (1).
  const double dx = c * b.x - s * b.y;  // x3 − x1
  const double dy = s * b.x + c * b.y;  // y3 − y1
  Pose2 r;
  r.x = dx + a.x;
  r.y = dy + a.y;
  r.theta = wrap_angle(a.theta + b.theta);
  if (J_a) {  // H of Eq. (3)
    *J_a << 1.0, 0.0, -dy, 0.0, 1.0, dx, 0.0, 0.0, 1.0;
  }
  if (J_b) {  // K of Eq. (3)
    *J_b << c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0;
  }
  return r;
}

Pose2 inverse(const Pose2& a, Pose2::Jacobian* J_a) {
  const double c = std::cos(a.theta), s = std::sin(a.theta);
  // Eq. (5).
  Pose2 r;
  r.x = -a.x * c - a.y * s;
  r.y = a.x * s - a.y * c;
  r.theta = wrap_angle(-a.theta);
  if (J_a) {  // Eq. (7)
    *J_a << -c, -s, r.y, s, -c, -r.x, 0.0, 0.0, -1.0;
  }
  return r;
}

Pose2 between(const Pose2& a, const Pose2& b, Pose2::Jacobian* J_a, Pose2::Jacobian* J_b) {
  Pose2::Jacobian R, H;
  const Pose2 ai = inverse(a, J_a ? &R : nullptr);
  const Pose2 r = compose(ai, b, J_a ? &H : nullptr, J_b);
  if (J_a) *J_a = H * R;
  return r;
}

Pose2 plus(const Pose2& a, const Pose2::Tangent& d) {
  return Pose2(a.x + d(0), a.y + d(1), a.theta + d(2));
}

Pose2::Tangent minus(const Pose2& b, const Pose2& a) {
  return {b.x - a.x, b.y - a.y, wrap_angle(b.theta - a.theta)};
}

}  // namespace at
