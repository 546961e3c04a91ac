#include "atnet/pose2.hpp"

#include <cmath>

namespace atnet {

Pose2::Pose2(double x_, double y_, double theta)
    : x(x_), y(y_), theta_(wrap_angle(theta)), c_(std::cos(theta)), s_(std::sin(theta)) {}

Eigen::Matrix2d Pose2::rotation() const {
  Eigen::Matrix2d R;
  R << c_, -s_, s_, c_;
  return R;
}

Eigen::Vector2d Pose2::transform(const Eigen::Vector2d& p) const {
  return {c_ * p.x() - s_ * p.y() + x, s_ * p.x() + c_ * p.y() + y};
}

Pose2 compose(const Pose2& a, const Pose2& b, Pose2::Jacobian* J_a, Pose2::Jacobian* J_b) {
  const double c = a.c_, s = a.s_;
  // Eq. (1).
  const double dx = c * b.x - s * b.y;  // x3 − x1
  const double dy = s * b.x + c * b.y;  // y3 − y1
  Pose2 r;
  r.x = dx + a.x;
  r.y = dy + a.y;
  r.theta_ = wrap_angle(a.theta_ + b.theta_);
  // The rotation of θ1 + θ2 by the angle-sum formulas, renormalised by one Newton step of
  // 1/√n (n ≈ 1), so rounding cannot accumulate along a chain.
  const double rc = c * b.c_ - s * b.s_, rs = s * b.c_ + c * b.s_;
  const double f = 1.5 - 0.5 * (rc * rc + rs * rs);
  r.c_ = rc * f;
  r.s_ = rs * f;
  if (J_a) {  // H of Eq. (3)
    *J_a << 1.0, 0.0, -dy, 0.0, 1.0, dx, 0.0, 0.0, 1.0;
  }
  if (J_b) {  // K of Eq. (3)
    *J_b << c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0;
  }
  return r;
}

Pose2 inverse(const Pose2& a, Pose2::Jacobian* J_a) {
  const double c = a.c_, s = a.s_;
  // Eq. (5).
  Pose2 r;
  r.x = -a.x * c - a.y * s;
  r.y = a.x * s - a.y * c;
  r.theta_ = wrap_angle(-a.theta_);
  r.c_ = c;
  r.s_ = -s;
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
  return Pose2(a.x + d(0), a.y + d(1), a.theta() + d(2));
}

Pose2::Tangent minus(const Pose2& b, const Pose2& a) {
  return {b.x - a.x, b.y - a.y, wrap_angle(b.theta() - a.theta())};
}

}  // namespace atnet
